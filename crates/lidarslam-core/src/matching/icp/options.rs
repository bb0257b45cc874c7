//! The options of ICP: the metric, the robust kernel and the rest.

/// The error metric.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IcpMetric {
    PointToPoint,
    PointToLine,
}

/// The robust kernel applied to residual norms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobustKernel {
    /// Plain least squares.
    None,
    Huber,
    Cauchy,
}

crate::option_enum!(IcpMetric, RobustKernel);

crate::options! {
    /// Options of ICP.
    pub struct IcpOptions {
        /// Error metric: point_to_line (Censi 2008) or point_to_point.
        pub metric: IcpMetric = IcpMetric::PointToLine;
        /// Robust kernel on the residuals: cauchy, huber or none.
        pub kernel: RobustKernel = RobustKernel::Cauchy;
        /// Scale of the robust kernel, metres.
        pub kernel_scale_m: f64 = 0.05 => positive;
        /// Pairs farther apart than this (metres) are not used.
        pub max_correspondence_m: f64 = 0.5 => positive;
        /// Largest number of Gauss-Newton iterations.
        pub max_iterations: usize = 50 => count_within(0, 1000);
        /// Convergence: translation step below this (metres)...
        pub translation_tolerance_m: f64 = 1e-5 => positive;
        /// ...and rotation step below this (radians).
        pub rotation_tolerance_rad: f64 = 1e-5 => positive;
        /// Weight of a prior pulling the translation toward the prediction, per m^2
        /// (against point residuals in m^2): `w_t |t - t0|^2` is added to the cost. It pins
        /// directions the scan cannot observe (a corridor's axis) at the prediction instead
        /// of letting them drift, as Cartographer's translation weight does.
        pub prior_translation: f64 = 0.0 => non_negative;
        /// Weight of the prior on the rotation, per rad^2: `w_r (θ - θ0)^2`.
        pub prior_rotation: f64 = 0.0 => non_negative;
        /// Fading of the translational prior where the scan observes the position: in the
        /// directions of the eigenvectors of the normal equations' translation block, with
        /// eigenvalues `λ` (the scan's information, per m²), the weight is
        /// `w_t · fade / (fade + λ)`: nearly `w_t` along a corridor's axis (`λ` near 0), a
        /// small fraction of it where many points pin the position, so that a wrong
        /// prediction (a robot that starts or stops turning) no longer biases what the scan
        /// does observe. 0 = no fading (the isotropic `w_t`).
        pub prior_fade: f64 = 0.0 => non_negative;
    }
}
