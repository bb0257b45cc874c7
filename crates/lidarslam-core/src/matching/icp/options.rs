//! The options of ICP: the metric, the robust kernel and the rest.

/// The error metric.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IcpMetric {
    PointToPoint,
    PointToLine,
}

/// The robust kernel applied to residual norms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RobustKernel {
    /// Plain least squares.
    None,
    Huber,
    Cauchy,
}

/// Options of ICP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpOptions {
    pub metric: IcpMetric,
    pub kernel: RobustKernel,
    /// Scale of the robust kernel, metres.
    pub kernel_scale: f64,
    /// Pairs farther apart than this (metres) are not used.
    pub max_correspondence_distance: f64,
    pub max_iterations: usize,
    /// Convergence: translation step below this (metres)...
    pub translation_tolerance: f64,
    /// ...and rotation step below this (radians).
    pub rotation_tolerance: f64,
    /// Weights of a prior pulling the pose toward `initial`: `w_t |t - t0|^2 + w_r (θ - θ0)^2`
    /// is added to the cost (units: per m^2 and per rad^2, against point residuals in m^2).
    /// It pins directions the scan cannot observe (a corridor's axis) at the prediction
    /// instead of letting them drift, as Cartographer's translation/rotation weights do.
    pub prior_weight: [f64; 2],
    /// Fading of the translational prior where the scan observes the position: in the
    /// directions of the eigenvectors of the normal equations' translation block, with
    /// eigenvalues `λ` (the scan's information, per m²), the weight is
    /// `w_t · fade / (fade + λ)`: nearly `w_t` along a corridor's axis (`λ` near 0), a
    /// small fraction of it where many points pin the position, so that a wrong
    /// prediction (a robot that starts or stops turning) no longer biases what the scan
    /// does observe. 0 = no fading (the isotropic `w_t`).
    pub prior_fade: f64,
}

impl Default for IcpOptions {
    fn default() -> Self {
        IcpOptions {
            metric: IcpMetric::PointToLine,
            kernel: RobustKernel::Cauchy,
            kernel_scale: 0.05,
            max_correspondence_distance: 0.5,
            max_iterations: 50,
            translation_tolerance: 1e-5,
            rotation_tolerance: 1e-5,
            prior_weight: [0.0, 0.0],
            prior_fade: 0.0,
        }
    }
}
