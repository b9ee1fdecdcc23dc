//! The routes: the page's assets, the JSON API (docs/web.md), BlueOS's
//! `/register_service`, log downloads. Everything is `GET` and read-only.

use super::{WebState, MAX_URI_BYTES, REQUEST_TIMEOUT};
use crate::web::board::TrackPoint;
use axum::body::Body;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Path as UrlPath, Query, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::UNIX_EPOCH;

const INDEX_HTML: &str = include_str!("assets/index.html");
const APP_JS: &str = include_str!("assets/app.js");
const STYLE_CSS: &str = include_str!("assets/style.css");
const ICON_SVG: &str = include_str!("assets/icon.svg");
/// The API contract, served at `/api` (and linked by `/register_service`).
const API_DOC: &str = include_str!("../../docs/web.md");

/// Longest log name accepted.
const MAX_NAME_LEN: usize = 128;

/// A JSON error `{"error": "…"}` with its status.
pub fn error(status: StatusCode, text: impl Into<String>) -> Response {
    #[derive(Serialize)]
    struct E {
        error: String,
    }
    (status, Json(E { error: text.into() })).into_response()
}

fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

/// BlueOS's helper polls this to list the extension (name, icon, page).
#[derive(Debug, Serialize)]
pub struct ServiceMetadata {
    pub name: &'static str,
    pub description: &'static str,
    pub icon: &'static str,
    pub company: &'static str,
    pub version: &'static str,
    pub webpage: &'static str,
    pub api: &'static str,
}

pub fn service_metadata() -> ServiceMetadata {
    ServiceMetadata {
        name: "reckon",
        description:
            "Calibrated DVL dead reckoning: position, k and β, surfacings, sensor health and logs",
        icon: "mdi-map-marker-path",
        company: "reckon",
        version: env!("CARGO_PKG_VERSION"),
        webpage: "/",
        api: "/api",
    }
}

/// The router (also used in-process by the tests and the benchmark).
pub fn router(state: WebState) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }),
        )
        .route(
            "/index.html",
            get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }),
        )
        .route(
            "/app.js",
            get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }),
        )
        .route(
            "/style.css",
            get(|| async { asset("text/css; charset=utf-8", STYLE_CSS) }),
        )
        .route(
            "/icon.svg",
            get(|| async { asset("image/svg+xml", ICON_SVG) }),
        )
        .route(
            "/api",
            get(|| async { asset("text/markdown; charset=utf-8", API_DOC) }),
        )
        .route(
            "/register_service",
            get(|| async { Json(service_metadata()) }),
        )
        .route("/api/status", get(status))
        .route("/api/track", get(track))
        .route("/api/calibration", get(calibration))
        .route("/api/logs", get(logs))
        .route("/api/logs/{name}", get(log_file))
        .fallback(|| async { error(StatusCode::NOT_FOUND, "no such page or API endpoint") })
        .layer(middleware::from_fn(guard))
        .with_state(state)
}

/// Refuse over-long URLs and non-GET methods; bound the handler's time.
async fn guard(req: Request, next: Next) -> Response {
    let uri_len = req.uri().path_and_query().map_or(0, |p| p.as_str().len());
    if uri_len > MAX_URI_BYTES {
        return error(
            StatusCode::URI_TOO_LONG,
            format!("URL of {uri_len} bytes; at most {MAX_URI_BYTES}"),
        );
    }
    if req.method() != axum::http::Method::GET && req.method() != axum::http::Method::HEAD {
        let mut r = error(
            StatusCode::METHOD_NOT_ALLOWED,
            "read-only: only GET and HEAD",
        );
        r.headers_mut()
            .insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
        return r;
    }
    match tokio::time::timeout(REQUEST_TIMEOUT, next.run(req)).await {
        Ok(r) => r,
        Err(_) => error(StatusCode::REQUEST_TIMEOUT, "request took too long"),
    }
}

async fn status(State(s): State<WebState>) -> Response {
    let view = s.view.borrow().clone();
    let mut status = view.status.clone();
    if let Some(dir) = &s.logs_dir {
        if let Ok(list) = list_logs(dir).await {
            if let Some(newest) =
                list.iter()
                    .filter(|l| l.name.ends_with(".tlog"))
                    .max_by(|a, b| {
                        (a.modified_unix_s, &a.name)
                            .partial_cmp(&(b.modified_unix_s, &b.name))
                            .unwrap_or(std::cmp::Ordering::Equal)
                    })
            {
                status.recorder.current_file = Some(newest.name.clone());
                status.recorder.bytes = Some(newest.bytes);
            }
        }
    }
    Json(status).into_response()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TrackQuery {
    since: Option<u64>,
}

#[derive(Serialize)]
struct TrackResponse<'a> {
    /// Pass as `since` next time to get only newer points.
    next: u64,
    points: &'a [TrackPoint],
    sigma_m: Option<f64>,
    surfacings: &'a [crate::web::board::Surfacing],
}

async fn track(
    State(s): State<WebState>,
    q: Result<Query<TrackQuery>, QueryRejection>,
) -> Response {
    let Query(q) = match q {
        Ok(q) => q,
        Err(e) => {
            return error(
                StatusCode::BAD_REQUEST,
                format!(
                    "{}: use /api/track?since=SEQ with SEQ a whole number",
                    e.body_text()
                ),
            )
        }
    };
    let view = s.view.borrow().clone();
    let since = q.since.unwrap_or(0);
    let start = view.track.partition_point(|p| p.seq < since);
    let next = view.track.last().map_or(since, |p| p.seq + 1).max(since);
    Json(TrackResponse {
        next,
        points: &view.track[start..],
        sigma_m: view.status.horizontal_sigma_m,
        surfacings: &view.status.surfacings,
    })
    .into_response()
}

async fn calibration(State(s): State<WebState>) -> Response {
    let view = s.view.borrow().clone();
    Json(&view.calibration).into_response()
}

/// One recorded file (`/api/logs`).
#[derive(Debug, Clone, Serialize)]
pub struct LogEntry {
    pub name: String,
    pub bytes: u64,
    pub modified_unix_s: f64,
    /// `/api/logs/{name}`.
    pub url: String,
}

/// Whether `name` can be a file of the recorder's directory: one path
/// component of `[A-Za-z0-9._-]`, not starting with a dot.
pub fn is_log_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

fn is_listed(name: &str) -> bool {
    is_log_name(name) && (name.ends_with(".tlog") || name.ends_with(".raw"))
}

async fn list_logs(dir: &Path) -> std::io::Result<Vec<LogEntry>> {
    let mut rd = tokio::fs::read_dir(dir).await?;
    let mut out = Vec::new();
    // Bounded: the recorder's disk budget keeps the directory small; stop at 10 000 anyway.
    while let Some(e) = rd.next_entry().await? {
        if out.len() >= 10_000 {
            break;
        }
        let name = e.file_name().to_string_lossy().into_owned();
        if !is_listed(&name) {
            continue;
        }
        let Ok(meta) = e.metadata().await else {
            continue;
        };
        if !meta.is_file() {
            continue;
        }
        let modified_unix_s = meta
            .modified()
            .ok()
            .and_then(|m| m.duration_since(UNIX_EPOCH).ok())
            .map_or(0.0, |d| d.as_secs_f64());
        out.push(LogEntry {
            url: format!("/api/logs/{name}"),
            name,
            bytes: meta.len(),
            modified_unix_s,
        });
    }
    out.sort_by(|a, b| b.name.cmp(&a.name));
    Ok(out)
}

async fn logs(State(s): State<WebState>) -> Response {
    #[derive(Serialize)]
    struct Logs {
        enabled: bool,
        logs: Vec<LogEntry>,
    }
    let Some(dir) = &s.logs_dir else {
        return Json(Logs {
            enabled: false,
            logs: Vec::new(),
        })
        .into_response();
    };
    match list_logs(dir).await {
        Ok(logs) => Json(Logs {
            enabled: true,
            logs,
        })
        .into_response(),
        // The recorder creates the directory; before that there is nothing to list.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Json(Logs {
            enabled: true,
            logs: Vec::new(),
        })
        .into_response(),
        Err(e) => error(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("cannot list the logs: {e}"),
        ),
    }
}

async fn log_file(State(s): State<WebState>, UrlPath(name): UrlPath<String>) -> Response {
    if !is_log_name(&name) {
        return error(
            StatusCode::BAD_REQUEST,
            "not a log name: one file name of letters, digits, '.', '_' and '-' (no path)",
        );
    }
    if !is_listed(&name) {
        return error(StatusCode::NOT_FOUND, format!("no log named {name}"));
    }
    let Some(dir) = &s.logs_dir else {
        return error(StatusCode::NOT_FOUND, "the recorder is off: no logs");
    };
    let path = dir.join(&name);
    // Never follow a link out of the directory.
    match tokio::fs::symlink_metadata(&path).await {
        Ok(m) if m.is_file() => {}
        _ => return error(StatusCode::NOT_FOUND, format!("no log named {name}")),
    }
    let file = match tokio::fs::File::open(&path).await {
        Ok(f) => f,
        Err(_) => return error(StatusCode::NOT_FOUND, format!("no log named {name}")),
    };
    // The file being written grows: send the bytes present now, with their length.
    let len = match file.metadata().await {
        Ok(m) => m.len(),
        Err(e) => return error(StatusCode::INTERNAL_SERVER_ERROR, format!("{e}")),
    };
    use tokio::io::AsyncReadExt;
    let body = Body::from_stream(tokio_util::io::ReaderStream::new(file.take(len)));
    (
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_LENGTH, len.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        body,
    )
        .into_response()
}
