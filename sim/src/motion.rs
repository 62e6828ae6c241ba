//! The scripted hand's motion primitives: straight moves ([`Segment`]) timed by a
//! demonstration's [`Style`], the minimum-jerk profile and the one pose interpolation
//! every scripted move, settle and manual check uses. Task planners produce segments;
//! the scripted operator plays them.

use nalgebra::{Isometry3, Translation3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

/// A straight move (minimum jerk) to a pose.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Segment {
    /// Where it ends.
    pub to: Isometry3<f64>,
    /// Gripper during the move.
    pub closed: bool,
    /// Duration in ticks (at least 1).
    pub ticks: u32,
    /// Whether path noise applies (free-space moves; not the last centimetres of a grasp).
    pub noisy: bool,
    /// How progress along the move grows with time.
    pub profile: Profile,
}

/// How a [`Segment`]'s progress grows with time.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Profile {
    /// Minimum jerk: from rest to rest, fastest in the middle.
    #[default]
    MinimumJerk,
    /// Constant speed from the first tick to the last, then rest: a person's slow final
    /// approach that stops on arrival. Its speed says nothing about how far is left, so
    /// a policy must read that from where the hand is, not from how it slowed.
    Cruise,
    /// From rest, ending at this multiple of the move's mean speed (0 to 3; a cubic):
    /// a move that flows into the next without stopping (a person does not halt above
    /// what they are about to grasp; a policy that saw them halt there closed there).
    EaseIn(f64),
}

impl Profile {
    /// Progress (0 to 1) at normalised time `tau` (0 to 1).
    pub fn progress(self, tau: f64) -> f64 {
        match self {
            Self::MinimumJerk => minimum_jerk(tau),
            Self::Cruise => tau.clamp(0.0, 1.0),
            Self::EaseIn(k) => {
                let (t, k) = (tau.clamp(0.0, 1.0), k.clamp(0.0, 3.0));
                (3.0 - k) * t * t + (k - 2.0) * t * t * t
            }
        }
    }

    /// Whether the hand is at rest when a move of this profile ends.
    pub fn ends_at_rest(self) -> bool {
        match self {
            // A cruise stops on arrival.
            Self::MinimumJerk | Self::Cruise => true,
            Self::EaseIn(_) => false,
        }
    }
}

/// Personal style of one demonstration.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Style {
    /// Speed factor (1 = nominal).
    pub speed: f64,
    /// Standard deviation of the path noise (m).
    pub noise_m: f64,
    /// Probability of a short pause after a move.
    pub pause_probability: f64,
    /// Probability of a re-grasp where a task allows one.
    pub regrasp_probability: f64,
}

/// Nominal free-space speed (m/s) and turn rate (rad/s) of the scripted hand.
pub const NOMINAL_SPEED: f64 = 0.35;
const NOMINAL_TURN: f64 = 1.5;

impl Style {
    /// A random style.
    pub fn sample(rng: &mut Pcg64Mcg) -> Self {
        Self {
            speed: rng.random_range(0.85..1.2),
            noise_m: rng.random_range(0.002..0.006),
            pause_probability: rng.random_range(0.0..0.25),
            regrasp_probability: rng.random_range(0.0..0.15),
        }
    }

    /// A move from `from` to `to`, timed by distance and this style's speed.
    pub fn move_to(
        &self,
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        closed: bool,
        speed_scale: f64,
        noisy: bool,
    ) -> Segment {
        let d = (to.translation.vector - from.translation.vector).norm();
        let a = from.rotation.angle_to(&to.rotation);
        let seconds = (d / (NOMINAL_SPEED * speed_scale)).max(a / NOMINAL_TURN) / self.speed;
        let ticks = ((seconds / 0.1).ceil() as u32).max(2);
        Segment {
            to: *to,
            closed,
            ticks,
            noisy,
            profile: Profile::MinimumJerk,
        }
    }

    /// [`Self::move_to`] at constant speed ([`Profile::Cruise`]), without path noise.
    pub fn cruise_to(
        &self,
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        closed: bool,
        speed_scale: f64,
    ) -> Segment {
        Segment {
            profile: Profile::Cruise,
            ..self.move_to(from, to, closed, speed_scale, false)
        }
    }

    /// Stay at `at` for `ticks` ticks.
    pub fn hold(at: &Isometry3<f64>, closed: bool, ticks: u32) -> Segment {
        Segment {
            to: *at,
            closed,
            ticks: ticks.max(1),
            noisy: false,
            profile: Profile::MinimumJerk,
        }
    }
}

/// The pose a fraction `s` (0 to 1) of the way from `from` to `to`: position lerped,
/// rotation slerped.
pub fn interpolate(from: &Isometry3<f64>, to: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(from.translation.vector.lerp(&to.translation.vector, s)),
        from.rotation.slerp(&to.rotation, s),
    )
}

/// `ticks` evenly spaced poses from `from` (excluded) to `to` (included).
pub fn straight_line(
    from: &Isometry3<f64>,
    to: &Isometry3<f64>,
    ticks: u32,
) -> Vec<Isometry3<f64>> {
    let n = ticks.max(1);
    (1..=n)
        .map(|k| interpolate(from, to, f64::from(k) / f64::from(n)))
        .collect()
}

/// The minimum-jerk progress at normalised time `tau` (0 to 1): zero velocity and
/// acceleration at both ends.
pub fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    10.0 * t.powi(3) - 15.0 * t.powi(4) + 6.0 * t.powi(5)
}

#[cfg(test)]
mod tests {
    use super::Profile;

    /// Speed (progress per unit time) at `tau`, by a central difference.
    fn speed(p: Profile, tau: f64) -> f64 {
        let h = 1e-6;
        (p.progress((tau + h).min(1.0)) - p.progress((tau - h).max(0.0)))
            / ((tau + h).min(1.0) - (tau - h).max(0.0))
    }

    #[test]
    fn every_profile_goes_from_start_to_end_and_only_minimum_jerk_arrives_slowing() {
        for p in [Profile::MinimumJerk, Profile::Cruise, Profile::EaseIn(0.4)] {
            assert!(p.progress(0.0).abs() < 1e-12 && (p.progress(1.0) - 1.0).abs() < 1e-12);
            let mut last = 0.0;
            for k in 1..=100 {
                let x = p.progress(f64::from(k) / 100.0);
                assert!(x >= last, "{p:?} goes backwards at {k}");
                last = x;
            }
        }
        assert!(speed(Profile::MinimumJerk, 1.0).abs() < 1e-3);
        assert!(
            (speed(Profile::Cruise, 0.999) - 1.0).abs() < 1e-6,
            "cruise: constant speed"
        );
        // EaseIn(k): from rest to k times the mean speed.
        assert!(speed(Profile::EaseIn(0.4), 0.0).abs() < 1e-3);
        assert!((speed(Profile::EaseIn(0.4), 1.0) - 0.4).abs() < 1e-3);
        assert!(!Profile::EaseIn(0.4).ends_at_rest() && Profile::Cruise.ends_at_rest());
    }
}
