//! How a lab ends a program: Ctrl-C or SIGTERM. Every program of the workspace
//! that closes its ports (unregistering them) on the way out waits on this.

/// Resolves at Ctrl-C or SIGTERM, naming which; never, where SIGTERM cannot be
/// watched (Ctrl-C alone then ends nothing, rather than ending at once).
pub async fn ctrl_c_or_term() -> &'static str {
    let Ok(mut term) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) else {
        return std::future::pending().await;
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => "Ctrl-C",
        _ = term.recv() => "SIGTERM",
    }
}
