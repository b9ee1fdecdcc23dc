# BlueOS extension image of reckon (docs/blueos.md).
#
# Build from the repository root, for the Pi's architectures:
#   docker buildx build --platform linux/arm64,linux/arm/v7 \
#       -f deploy/blueos/Dockerfile -t YOUR-DOCKERHUB-USER/blueos-reckon:0.1.0 --push .
#
# Stage 1 cross-compiles reckon on the build machine's own architecture
# (fast: no emulation); stage 2 is a small Debian with the binary, the
# default configuration and the entrypoint.

FROM --platform=$BUILDPLATFORM rust:1.88-bookworm AS build
ARG TARGETPLATFORM
RUN set -eu; \
    case "$TARGETPLATFORM" in \
      linux/arm64*)  echo aarch64-unknown-linux-gnu     > /rust-target; echo "gcc-aarch64-linux-gnu libc6-dev-arm64-cross" > /cross-pkgs ;; \
      linux/arm/v7)  echo armv7-unknown-linux-gnueabihf > /rust-target; echo "gcc-arm-linux-gnueabihf libc6-dev-armhf-cross" > /cross-pkgs ;; \
      linux/amd64)   echo x86_64-unknown-linux-gnu      > /rust-target; echo "gcc-x86-64-linux-gnu libc6-dev-amd64-cross" > /cross-pkgs ;; \
      *) echo "unsupported platform $TARGETPLATFORM" >&2; exit 1 ;; \
    esac; \
    apt-get update; \
    apt-get install -y --no-install-recommends $(cat /cross-pkgs); \
    rm -rf /var/lib/apt/lists/*; \
    rustup target add "$(cat /rust-target)"
ENV CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc \
    CARGO_TARGET_ARMV7_UNKNOWN_LINUX_GNUEABIHF_LINKER=arm-linux-gnueabihf-gcc \
    CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_LINKER=x86_64-linux-gnu-gcc
WORKDIR /src
COPY . .
RUN set -eu; T="$(cat /rust-target)"; \
    cargo build --release --locked --target "$T" --bin reckon; \
    cp "target/$T/release/reckon" /reckon

FROM debian:bookworm-slim
COPY --from=build /reckon /usr/local/bin/reckon
COPY config/blueos.toml /usr/share/reckon/blueos.toml
COPY deploy/blueos/entrypoint.sh /usr/local/bin/reckon-entrypoint
RUN chmod 0755 /usr/local/bin/reckon-entrypoint /usr/local/bin/reckon

# BlueOS extension metadata (read by BlueOS's extension manager; each JSON
# label is parsed by tests/blueos.rs).
LABEL version="0.1.0"
LABEL permissions='\
{\
  "ExposedPorts": {\
    "8765/tcp": {}\
  },\
  "HostConfig": {\
    "NetworkMode": "host",\
    "Binds": [\
      "/usr/blueos/extensions/reckon:/data",\
      "/dev:/dev"\
    ],\
    "DeviceCgroupRules": [\
      "c 188:* rmw",\
      "c 166:* rmw",\
      "c 204:* rmw",\
      "c 4:* rmw"\
    ],\
    "RestartPolicy": {\
      "Name": "unless-stopped"\
    },\
    "LogConfig": {\
      "Type": "json-file",\
      "Config": {\
        "max-size": "10m",\
        "max-file": "3"\
      }\
    }\
  }\
}'
LABEL authors='[\
  {\
    "name": "reckon developers",\
    "email": "reckon@example.invalid"\
  }\
]'
LABEL company='{\
  "about": "Calibrated DVL dead reckoning for ArduSub and PX4",\
  "name": "reckon",\
  "email": "reckon@example.invalid"\
}'
LABEL type="device-integration"
LABEL tags='[\
  "navigation",\
  "positioning",\
  "dvl"\
]'
LABEL readme="https://raw.githubusercontent.com/YOUR-GITHUB-USER/reckon/{tag}/docs/blueos.md"
LABEL links='{\
  "website": "https://github.com/YOUR-GITHUB-USER/reckon",\
  "support": "https://github.com/YOUR-GITHUB-USER/reckon/issues"\
}'
LABEL requirements="core >= 1.1"

ENTRYPOINT ["/usr/local/bin/reckon-entrypoint"]
