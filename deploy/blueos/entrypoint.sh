#!/bin/sh
# BlueOS extension entrypoint: on first start, write the default
# configuration into the extension's folder (bound at /data); afterwards
# keep whatever the user made of it. Then run reckon in the foreground.
set -eu

DATA="${RECKON_DATA:-/data}"
DEFAULT="${RECKON_DEFAULT_CONFIG:-/usr/share/reckon/blueos.toml}"
RECKON="${RECKON_BIN:-/usr/local/bin/reckon}"
CONFIG="$DATA/reckon.toml"

mkdir -p "$DATA/logs"
if [ ! -e "$CONFIG" ]; then
    # Written whole or not at all: a half-copied file must not pass for the user's.
    cp "$DEFAULT" "$CONFIG.tmp"
    mv "$CONFIG.tmp" "$CONFIG"
    echo "reckon: wrote the default configuration to $CONFIG (edit it there; it is kept)" >&2
else
    echo "reckon: using $CONFIG" >&2
fi

exec "$RECKON" ${RECKON_ARGS:-} run --config "$CONFIG"
