//! Options of the whole system, and of how it builds and optimizes its pose graph.

use crate::frontend::FrontendOptions;
use crate::loop_closure::LoopClosureOptions;
use crate::options::Angle;

crate::options! {
    /// The full SLAM pipeline: frontend tracking, submaps, loop closure, pose graph.
    pub struct SlamOptions {
        /// Returns farther than this from the sensor (metres) are not used at all (the
        /// readers drop them before tracking).
        pub max_range_m: f64 = 80.0 => positive_or_inf;
        /// Odometry-free tracking against submaps.
        pub frontend: FrontendOptions = FrontendOptions::default();
        /// Loop closure.
        pub loop_closure: LoopClosureOptions = LoopClosureOptions::default();
        /// The pose graph: its constraints and when it is optimized.
        pub pose_graph: PoseGraphOptions = PoseGraphOptions::default();
    }
}

crate::options! {
    /// The pose graph: chain constraints from tracking, loop closures, the optimizer.
    pub struct PoseGraphOptions {
        /// Standard deviation of a tracking (chain) constraint, metres...
        pub tracking_sigma_m: f64 = 0.02 => positive;
        /// ...and degrees.
        pub tracking_sigma_deg: Angle = Angle::degrees(0.2) => angle_positive_up_to(180.0);
        /// Standard deviation of a loop-closure constraint, metres...
        pub closure_sigma_m: f64 = 0.05 => positive;
        /// ...and degrees.
        pub closure_sigma_deg: Angle = Angle::degrees(1.0) => angle_positive_up_to(180.0);
        /// Huber kernel scale of loop closures (on the Mahalanobis norm): bounded
        /// influence, yet a closure far from the current estimate still pulls (a Cauchy
        /// kernel would ignore the very closures that correct a long loop's drift).
        internal closure_kernel: f64 = 2.0 => positive;
        /// After the final optimization, loop closures whose Mahalanobis error
        /// `sqrt(e^T Omega e)` still exceeds this are removed as inconsistent with the
        /// rest of the graph, and the graph is optimized again (0 = off)...
        internal closure_outlier: f64 = 3.0 => non_negative;
        /// ...for at most this many rounds.
        internal outlier_rounds: usize = 3 => count_within(0, 20);
        /// Re-optimize after this many new nodes, if closures arrived meanwhile.
        internal optimize_every: usize = 50;
        /// A periodic optimization runs in the background; its poses enter the graph this
        /// many loop-search rounds after it started (a point fixed by the node count, so
        /// that the result does not depend on timing).
        internal apply_lag: usize = 2 => count_within(1, 1000);
        /// Optimizer iterations (Cholesky factorizations) of a periodic optimization...
        internal iterations: usize = 10 => count_within(0, 1000);
        /// ...and of the final optimization.
        internal final_iterations: usize = 50 => count_within(0, 1000);
        /// For tests and benchmarks only: a drift injected into every tracking constraint,
        /// degrees of turn per metre travelled (a gyro-like bias; the submaps stay true,
        /// the chain between them bends, as drift bends a long loop)...
        pub inject_drift_deg_per_m: f64 = 0.0 => finite;
        /// ...and a relative error of the constraints' translation (0.01 = 1 % too long).
        pub inject_scale: f64 = 0.0 => fraction;
    }
}
