//! Auxiliary labels inferred the way a real robot would have to (paper appendix B): the
//! object's position from the full history of the right gripper's pose and open/close
//! status, never from the simulator. Computed once an episode has ended, since the
//! history after a tick says where the object was before it was touched.

use nalgebra::Vector3;

/// How the task moves its object.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum ObjectHandling {
    /// Pushed by the closed gripper at table height (pushing): it ends where the last
    /// push left it, `contact_ahead_m` ahead of the tool point along the push and
    /// `below_tool_m` below it; back in time it stays put except while the tool, moving
    /// low toward it, is in contact, when it sat that far ahead of the tool.
    Pushed {
        /// Distance from the tool point to the object's centre along a push (m).
        contact_ahead_m: f64,
        /// Height of the tool point above the object's centre while pushing (m).
        below_tool_m: f64,
    },
    /// Grasped and carried (grasp-and-place, grasp-drop-push): it sits at the tool point
    /// from the grasp until the release, where it stays (moved along by later pushes of
    /// the closed gripper, as a bowl carries an apple); before the grasp it was where it
    /// was grasped.
    Carried,
}

/// Horizontal speed above which a low, closed gripper is pushing (m per 10 Hz tick).
const PUSH_STEP_M: f64 = 0.002;
/// A pushing tool this near (horizontally) to where the object is pushes it (m).
const CONTACT_M: f64 = 0.015;
/// The gripper closing this near where it let go of the object grasps it again (m).
const REGRASP_M: f64 = 0.03;
/// A push happens within this height of the episode's lowest tool point (m).
const PUSH_BAND_M: f64 = 0.015;

/// The object's position at every tick (base frame) from the tool point `tool[t]` and
/// the gripper state `closed[t]`; `None` before anything tells where it is.
pub fn infer_object_positions(
    handling: ObjectHandling,
    tool: &[Vector3<f64>],
    closed: &[bool],
) -> Vec<Option<Vector3<f64>>> {
    let n = tool.len().min(closed.len());
    let lowest = tool.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    // Ticks where a low, closed gripper moves sideways: pushes.
    let pushing: Vec<bool> = (0..n)
        .map(|t| {
            t > 0
                && closed[t]
                && closed[t - 1]
                && tool[t].z < lowest + PUSH_BAND_M
                && (tool[t] - tool[t - 1]).xy().norm() > PUSH_STEP_M
                && (tool[t].z - tool[t - 1].z).abs() < PUSH_STEP_M
        })
        .collect();
    let mut out = vec![None; n];
    match handling {
        ObjectHandling::Pushed {
            contact_ahead_m,
            below_tool_m,
        } => {
            // Backwards from the end: the object ends where the last push left it, and
            // going back in time it stays put except at ticks where the tool, moving low
            // toward it, is in contact (the object then sat `contact_ahead_m` ahead).
            let step_dir = |t: usize| {
                let d = tool[t] - tool[t - 1];
                Vector3::new(d.x, d.y, 0.0).try_normalize(1e-9)
            };
            let place = |p: &Vector3<f64>, dir: &Vector3<f64>| {
                p + dir * contact_ahead_m - Vector3::new(0.0, 0.0, below_tool_m)
            };
            let Some(last) = (1..n).rev().find(|&t| pushing[t]) else {
                return out;
            };
            let Some(dir) = step_dir(last) else {
                return out;
            };
            let mut at = place(&tool[last], &dir);
            for o in out.iter_mut().skip(last) {
                *o = Some(at);
            }
            for t in (1..=last).rev() {
                out[t] = Some(at);
                if pushing[t]
                    && let Some(dir) = step_dir(t)
                    && (place(&tool[t], &dir) - at).xy().norm() < CONTACT_M
                {
                    at = place(&tool[t - 1], &dir);
                }
            }
            out[0] = Some(at);
        }
        ObjectHandling::Carried => {
            let grasp = (1..n)
                .find(|&t| closed[t] && !closed[t - 1])
                .or_else(|| (n > 0 && closed[0]).then_some(0));
            let Some(g) = grasp else {
                return out;
            };
            for o in out.iter_mut().take(g) {
                *o = Some(tool[g]);
            }
            let mut at = tool[g];
            let mut carried = true;
            for t in g..n {
                if carried {
                    if closed[t] {
                        at = tool[t];
                    } else {
                        carried = false;
                    }
                } else if closed[t] && !closed[t - 1] && (tool[t] - at).norm() < REGRASP_M {
                    // Closed again around it (a re-grasp).
                    carried = true;
                    at = tool[t];
                } else if pushing[t] {
                    // Pushed along with what it rests in.
                    let d = tool[t] - tool[t - 1];
                    at += Vector3::new(d.x, d.y, 0.0);
                }
                out[t] = Some(at);
            }
        }
    }
    out
}
