//! `orchestrate serve`: the grasp service over HTTP (axum on one tokio thread).
//!
//! - `POST /grasp`: a [`Request`] as JSON; 200 with the [`Answer`] (its `grasp` null and
//!   `no_grasp` saying why when the image offers none), 4xx with `{"error", "field",
//!   "expected"}` for a request that cannot be planned on, 503 when the queue is full.
//! - `GET /health`: the model, the settings' source and the counts served.
//!
//! The model is loaded once, on a thread of its own that plans one request at a time with the
//! numerics class's threads: requests queue for it (a bounded queue) instead of competing for
//! the cores. Decoding and the checks run on the I/O thread, so a bad request never reaches
//! the model, and a panic while planning fails that request only. SIGTERM or Ctrl-C stop
//! accepting, let the requests in flight finish, and end the process with status 0.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};

use anyhow::{Context, Result};
use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::json;
use tokio::sync::oneshot;

use super::{Answer, Decoded, Problem, Request, ServeJob, Service, Settings};

/// A decoded request waiting for the model, and where its answer goes.
struct Work {
    frame: Decoded,
    reply: oneshot::Sender<Result<Answer, String>>,
}

/// What the handlers share.
struct Shared {
    settings: Settings,
    max_body_bytes: usize,
    queue: SyncSender<Work>,
    waiting: AtomicUsize,
    served: AtomicUsize,
    refused: AtomicUsize,
}

/// Serves `job` until SIGTERM or Ctrl-C; prints `{"listening": "ADDR"}` on stdout once ready.
pub fn serve(job: ServeJob) -> Result<()> {
    let (queue, work) = std::sync::mpsc::sync_channel::<Work>(job.queue.max(1));
    let (ready, loaded) = std::sync::mpsc::channel::<Result<()>>();
    let (settings, numerics) = (job.settings.clone(), job.numerics);
    let model = std::thread::Builder::new()
        .name("model".into())
        .spawn(move || {
            let mut service = match Service::load(settings, &numerics) {
                Ok(service) => {
                    let _ = ready.send(Ok(()));
                    service
                }
                Err(e) => {
                    let _ = ready.send(Err(e));
                    return;
                }
            };
            for w in work {
                let answer = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    service.answer(&w.frame)
                }));
                let answer = match answer {
                    Ok(Ok(answer)) => Ok(answer),
                    Ok(Err(e)) => Err(format!("{e:#}")),
                    Err(_) => Err("the planner panicked on this request".to_string()),
                };
                // The client may have gone; the next request does not care.
                let _ = w.reply.send(answer);
            }
        })?;
    loaded
        .recv()
        .context("the model thread ended before loading")??;
    let shared = Arc::new(Shared {
        settings: job.settings.clone(),
        max_body_bytes: job.max_body_bytes,
        queue,
        waiting: AtomicUsize::new(0),
        served: AtomicUsize::new(0),
        refused: AtomicUsize::new(0),
    });
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .build()?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(job.bind)
            .await
            .with_context(|| format!("cannot listen on {}", job.bind))?;
        let addr = listener.local_addr()?;
        println!("{}", json!({ "listening": addr.to_string() }));
        eprintln!(
            "serving {} ({}) on http://{addr}: POST /grasp, GET /health",
            job.settings.model.display(),
            job.settings.source
        );
        let app = Router::new()
            .route("/grasp", post(grasp))
            .route("/health", get(health))
            .fallback(|| async {
                error(
                    StatusCode::NOT_FOUND,
                    &Problem::new("path", "POST /grasp or GET /health"),
                )
            })
            .with_state(shared.clone());
        axum::serve(listener, app)
            .with_graceful_shutdown(stop_signal())
            .await
            .context("the server failed")
    })?;
    let (served, refused) = (
        shared.served.load(Ordering::Relaxed),
        shared.refused.load(Ordering::Relaxed),
    );
    // The queue's sender goes with the last handler: the model thread then ends.
    drop(shared);
    let _ = model.join();
    eprintln!("stopped after {served} answers and {refused} refused requests");
    Ok(())
}

async fn stop_signal() {
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .expect("SIGTERM can be caught");
    tokio::select! {
        _ = term.recv() => {}
        _ = tokio::signal::ctrl_c() => {}
    }
    eprintln!("stopping: letting the requests in flight finish");
}

fn json_response(status: StatusCode, body: &serde_json::Value) -> Response {
    (
        status,
        [(header::CONTENT_TYPE, "application/json")],
        body.to_string(),
    )
        .into_response()
}

fn error(status: StatusCode, problem: &Problem) -> Response {
    json_response(
        status,
        &json!({
            "error": problem.to_string(),
            "field": problem.field,
            "expected": problem.expected,
        }),
    )
}

async fn health(State(shared): State<Arc<Shared>>) -> Response {
    json_response(
        StatusCode::OK,
        &json!({
            "status": "ok",
            "model": shared.settings.model,
            "source": shared.settings.source,
            "approach": shared.settings.policy.approach,
            "waiting": shared.waiting.load(Ordering::Relaxed),
            "served": shared.served.load(Ordering::Relaxed),
            "refused": shared.refused.load(Ordering::Relaxed),
        }),
    )
}

async fn grasp(State(shared): State<Arc<Shared>>, request: axum::extract::Request) -> Response {
    let response = answer(&shared, request).await;
    if !response.status().is_success() {
        shared.refused.fetch_add(1, Ordering::Relaxed);
    }
    response
}

async fn answer(shared: &Shared, request: axum::extract::Request) -> Response {
    let limit = shared.max_body_bytes;
    let too_large = || {
        error(
            StatusCode::PAYLOAD_TOO_LARGE,
            &Problem::new(
                "body",
                format!("a request of at most {limit} bytes (the server's --max-body-mb)"),
            ),
        )
    };
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<usize>().ok());
    if declared.is_some_and(|n| n > limit) {
        return too_large();
    }
    let Ok(body) = axum::body::to_bytes(request.into_body(), limit).await else {
        return too_large();
    };
    let request: Request = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => {
            return error(
                StatusCode::BAD_REQUEST,
                &Problem::new(
                    "body",
                    format!(
                        "a JSON object {{depth: {{npy|npz|png: base64}}, mask?, intrinsics?, \
                         t_world_camera?, frame?}}: {e}"
                    ),
                ),
            );
        }
    };
    let frame = match shared.settings.decode(&request) {
        Ok(frame) => frame,
        Err(problem) => return error(StatusCode::UNPROCESSABLE_ENTITY, &problem),
    };
    let (reply, answer) = oneshot::channel();
    match shared.queue.try_send(Work { frame, reply }) {
        Ok(()) => {}
        Err(TrySendError::Full(_)) => {
            return error(
                StatusCode::SERVICE_UNAVAILABLE,
                &Problem::new(
                    "queue",
                    "a free place: the queue is full (the server's --queue); retry later",
                ),
            );
        }
        Err(TrySendError::Disconnected(_)) => {
            return error(
                StatusCode::INTERNAL_SERVER_ERROR,
                &Problem::new("model", "a running model thread; it has stopped"),
            );
        }
    }
    shared.waiting.fetch_add(1, Ordering::Relaxed);
    let answered = answer.await;
    shared.waiting.fetch_sub(1, Ordering::Relaxed);
    match answered {
        Ok(Ok(answer)) => {
            shared.served.fetch_add(1, Ordering::Relaxed);
            json_response(
                StatusCode::OK,
                &serde_json::to_value(&answer).expect("an answer is JSON"),
            )
        }
        Ok(Err(e)) => error(
            StatusCode::INTERNAL_SERVER_ERROR,
            &Problem::new("model", format!("a plan; planning failed: {e}")),
        ),
        Err(_) => error(
            StatusCode::INTERNAL_SERVER_ERROR,
            &Problem::new("model", "an answer; the model thread dropped the request"),
        ),
    }
}
