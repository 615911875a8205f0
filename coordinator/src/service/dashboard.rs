//! The web dashboard's pages: the job list and workers, a job's page, the login form; their assets are compiled in (nothing is fetched at run time).
//!
//! The pages are static HTML filled with the session's CSRF token (and the
//! job id); `app.js` polls the `/v1` API with the session cookie for
//! everything shown, so the pages hold no state of their own.

use super::AppState;
use super::routes::{PageSession, token_matches};
use super::session::{clear_cookie, cross_origin, set_cookie};
use axum::Extension;
use axum::extract::{Form, Path, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};

const INDEX_HTML: &str = include_str!("dashboard/index.html");
const JOB_HTML: &str = include_str!("dashboard/job.html");
const LOGIN_HTML: &str = include_str!("dashboard/login.html");
const APP_JS: &str = include_str!("dashboard/app.js");
const STYLE_CSS: &str = include_str!("dashboard/style.css");

/// Scripts and images from this origin only; no framing (clickjacking).
const PAGE_HEADERS: [(header::HeaderName, &str); 4] = [
    (header::CONTENT_TYPE, "text/html; charset=utf-8"),
    (header::CACHE_CONTROL, "no-store"),
    (header::X_FRAME_OPTIONS, "DENY"),
    (
        header::CONTENT_SECURITY_POLICY,
        "default-src 'self'; img-src 'self' data: blob:; media-src 'self'; frame-ancestors 'none'; form-action 'self'",
    ),
];

/// Text for an HTML text node or a quoted attribute.
fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;").replace('\'', "&#39;")
}

fn html(status: StatusCode, body: String) -> Response {
    (status, PAGE_HEADERS, body).into_response()
}

fn fill(template: &str, session: &PageSession) -> String {
    template
        .replace("{{csrf}}", &escape(&session.csrf))
        .replace("{{login}}", if session.id.is_some() { "1" } else { "" })
}

pub(super) async fn index(Extension(session): Extension<PageSession>) -> Response {
    html(StatusCode::OK, fill(INDEX_HTML, &session))
}

pub(super) async fn job_page(Extension(session): Extension<PageSession>, Path(id): Path<String>) -> Response {
    html(StatusCode::OK, fill(JOB_HTML, &session).replace("{{job}}", &escape(&id)))
}

fn login_page(status: StatusCode, error: &str) -> Response {
    let message = if error.is_empty() { String::new() } else { format!("<p class=\"error\">{}</p>", escape(error)) };
    html(status, LOGIN_HTML.replace("{{error}}", &message))
}

/// The login form; a service without a token needs none, so it sends the browser on.
pub(super) async fn login_form(State(state): State<AppState>) -> Response {
    if state.token.is_none() {
        return Redirect::to("/").into_response();
    }
    login_page(StatusCode::OK, "")
}

/// `POST /login` form body.
#[derive(Debug, serde::Deserialize)]
pub(super) struct LoginForm {
    token: String,
}

/// Checks the token and sets the session cookie; a wrong one gets the
/// form again with the reason and no cookie.
pub(super) async fn login(
    State(state): State<AppState>,
    headers: HeaderMap,
    form: Result<Form<LoginForm>, axum::extract::rejection::FormRejection>,
) -> Response {
    let Some(token) = &state.token else { return Redirect::to("/").into_response() };
    if cross_origin(&headers) {
        return login_page(StatusCode::FORBIDDEN, "log in from this service's own page");
    }
    let Ok(Form(form)) = form else {
        return login_page(StatusCode::BAD_REQUEST, "send the token as the form field \"token\"");
    };
    if !token_matches(form.token.as_bytes(), token.as_bytes()) {
        tracing::warn!("dashboard login with a wrong token");
        return login_page(StatusCode::UNAUTHORIZED, "wrong token");
    }
    match state.sessions.create(std::time::Instant::now()) {
        Ok(session) => {
            (StatusCode::SEE_OTHER, [(header::SET_COOKIE, set_cookie(&session.id)), (header::LOCATION, "/".into())])
                .into_response()
        }
        Err(e) => {
            tracing::error!(error = %e, "no random bytes for a session id");
            login_page(StatusCode::INTERNAL_SERVER_ERROR, "internal error; the coordinator's log has the details")
        }
    }
}

/// Ends the session (the router checked its CSRF token) and clears the cookie.
pub(super) async fn logout(State(state): State<AppState>, Extension(session): Extension<PageSession>) -> Response {
    if let Some(id) = &session.id {
        state.sessions.remove(id);
    }
    (StatusCode::SEE_OTHER, [(header::SET_COOKIE, clear_cookie()), (header::LOCATION, "/login".into())]).into_response()
}

pub(super) async fn script() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], APP_JS)
}

pub(super) async fn style() -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], STYLE_CSS)
}
