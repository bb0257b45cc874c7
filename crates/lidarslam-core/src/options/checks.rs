//! The checks an options field can name after `=>` (see [`crate::options!`]).

use super::Angle;

type Check<T> = std::result::Result<(), T>;

/// A finite number.
pub fn finite(v: &f64) -> Check<String> {
    if v.is_finite() {
        Ok(())
    } else {
        Err("must be a finite number".into())
    }
}

/// A finite number > 0.
pub fn positive(v: &f64) -> Check<String> {
    if v.is_finite() && *v > 0.0 {
        Ok(())
    } else {
        Err("must be a finite number > 0".into())
    }
}

/// A finite number >= 0.
pub fn non_negative(v: &f64) -> Check<String> {
    if v.is_finite() && *v >= 0.0 {
        Ok(())
    } else {
        Err("must be a finite number >= 0".into())
    }
}

/// A fraction: a number within [0, 1] (a score bar).
pub fn fraction(v: &f64) -> Check<String> {
    if (0.0..=1.0).contains(v) {
        Ok(())
    } else {
        Err("must be within [0, 1]".into())
    }
}

/// An angle within [0, `max_deg`] degrees.
pub fn angle_up_to(max_deg: f64) -> impl Fn(&Angle) -> Check<String> {
    angle_within(0.0, max_deg)
}

/// A count within [`lo`, `hi`].
pub fn count_within(lo: usize, hi: usize) -> impl Fn(&usize) -> Check<String> {
    within(lo, hi)
}

/// A number > 0, possibly infinite (a range or a time with no limit).
pub fn positive_or_inf(v: &f64) -> Check<String> {
    if *v > 0.0 {
        Ok(())
    } else {
        Err("must be > 0 (inf = no limit)".into())
    }
}

/// A number >= 0, possibly infinite.
pub fn non_negative_or_inf(v: &f64) -> Check<String> {
    if *v >= 0.0 {
        Ok(())
    } else {
        Err("must be >= 0 (inf = no limit)".into())
    }
}

/// An angle within (0, `max_deg`] degrees.
pub fn angle_positive_up_to(max_deg: f64) -> impl Fn(&Angle) -> Check<String> {
    move |a| {
        if a.deg() > 0.0 && a.deg() <= max_deg {
            Ok(())
        } else {
            Err(format!("must be within (0, {max_deg}] degrees"))
        }
    }
}

/// A value within [`lo`, `hi`] (a NaN is not): a size, a window or a count whose work or
/// memory grows with it, bounded where larger values stop making sense (see each
/// field's check).
pub fn within<T: PartialOrd + Copy + std::fmt::Display>(
    lo: T,
    hi: T,
) -> impl Fn(&T) -> Check<String> {
    move |v| {
        if (lo..=hi).contains(v) {
            Ok(())
        } else {
            Err(format!("must be within [{lo}, {hi}]"))
        }
    }
}

/// An angle within [`lo_deg`, `hi_deg`] degrees.
pub fn angle_within(lo_deg: f64, hi_deg: f64) -> impl Fn(&Angle) -> Check<String> {
    move |a| {
        if (lo_deg..=hi_deg).contains(&a.deg()) {
            Ok(())
        } else {
            Err(format!("must be within [{lo_deg}, {hi_deg}] degrees"))
        }
    }
}
