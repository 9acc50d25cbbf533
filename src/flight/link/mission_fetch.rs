//! The tokio side of getting somewhere: the autopilot's home (HOME_POSITION, to place geodetic
//! goals and mission items in the local frame) and its mission, downloaded over an open
//! [`Link`] with the pure [`MissionDownload`] client. Before take-off only.

use std::time::Duration;

use mavlink::dialects::ardupilotmega::MISSION_ITEM_INT_DATA;

use super::codec;
use super::connection::{Link, LinkError};
use super::mission_download::{
    DownloadError, MissionDownload, MISSION_MAX_RETRIES, MISSION_REQUEST_TIMEOUT_S,
};
use super::telemetry::{AutopilotId, HomeFix};

/// HOME_POSITION's message id.
const HOME_POSITION_ID: u32 = 242;
/// Ask for HOME_POSITION again after this long without one, seconds.
const HOME_RETRY_S: f64 = 1.0;

/// Why the mission could not be fetched.
#[derive(Debug, thiserror::Error)]
pub enum FetchError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error(transparent)]
    Download(#[from] DownloadError),
    #[error(
        "no HOME_POSITION from the autopilot within {timeout_s} s: geodetic goals and mission \
         items need the home to be placed in the local frame; wait for a position fix (and \
         home) on the vehicle, or give the goal in local metres (--goal N,E)"
    )]
    NoHome { timeout_s: f64 },
}

/// The autopilot's home, asking for it (MAV_CMD_REQUEST_MESSAGE) every second until
/// `timeout_s`.
pub async fn home(link: &Link, id: &AutopilotId, timeout_s: f64) -> Result<HomeFix, FetchError> {
    let target = Link::target_of(id);
    let start_s = link.shared.now_s();
    let mut asked_s = f64::NEG_INFINITY;
    loop {
        if let Some(h) = link.shared.telemetry().home {
            return Ok(h);
        }
        let now = link.shared.now_s();
        if now - start_s > timeout_s {
            return Err(FetchError::NoHome { timeout_s });
        }
        if now - asked_s >= HOME_RETRY_S {
            link.send(&codec::request_message(target, HOME_POSITION_ID))
                .await?;
            asked_s = now;
        }
        let _ = tokio::time::timeout(
            Duration::from_millis(100),
            link.shared.any_notify.notified(),
        )
        .await;
    }
}

/// Downloads the autopilot's mission (every item, in seq order; ArduPilot's home at seq 0
/// included: `mission_download::raw_items` leaves it out).
pub async fn mission(
    link: &Link,
    id: &AutopilotId,
) -> Result<Vec<MISSION_ITEM_INT_DATA>, FetchError> {
    let mut dl = MissionDownload::new(
        Link::target_of(id),
        MISSION_REQUEST_TIMEOUT_S,
        MISSION_MAX_RETRIES,
    );
    // Answers left from before (another client's transfer) are not ours.
    link.shared.telemetry().mission_inbox.clear();
    for m in dl.start(link.shared.now_s()) {
        link.send(&m).await?;
    }
    loop {
        let inbox = std::mem::take(&mut link.shared.telemetry().mission_inbox);
        let now = link.shared.now_s();
        let mut replies = Vec::new();
        for m in &inbox {
            replies.extend(dl.on_message(id.system, m, now));
        }
        replies.extend(dl.poll(now));
        for m in &replies {
            link.send(m).await?;
        }
        if let Some(outcome) = dl.outcome() {
            if dl.re_requests > 0 {
                tracing::info!("mission download: {} requests sent again", dl.re_requests);
            }
            return Ok(outcome.clone()?);
        }
        let _ = tokio::time::timeout(Duration::from_millis(50), link.shared.any_notify.notified())
            .await;
    }
}
