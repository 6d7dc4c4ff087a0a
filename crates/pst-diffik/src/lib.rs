//! Differential inverse kinematics as a small quadratic program, solved with Clarabel.
//!
//! One control step turns a commanded end-effector pose into a joint step `dq (n,)`:
//!
//! ```text
//! minimise   ½ ‖W (J dq − e)‖² + ½ w_post ‖dq − (q_post − q)‖² + ½ μ ‖dq‖²
//! subject to max(q_min − q, −v_max dt) ≤ dq ≤ min(q_max − q, v_max dt)   (each clamped to ±v_max dt)
//! ```
//!
//! where `J (6, n)` is the site Jacobian in the world frame (MuJoCo's `mj_jacSite`: rows
//! 0..3 translational, 3..6 rotational), `e (6,)` the pose error (target position minus
//! current, then the rotation vector of `q_target ⊗ q_current⁻¹`), `W` the task weights and
//! `q_post` the posture the redundant directions drift to. The joint and velocity limits are
//! hard constraints: the step never leaves the joint range nor exceeds `v_max` (beyond a
//! joint limit already, it moves back at most at `v_max`).
//!
//! `solve_batch` solves N independent problems in parallel with rayon.

mod error;
mod rotation;

pub use error::DiffIkError;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use rayon::prelude::*;

/// The limits and weights shared by every problem of a robot.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffIk {
    /// Lower joint limits `(n,)` in the joints' units (rad, m).
    pub q_min: Vec<f64>,
    /// Upper joint limits `(n,)`.
    pub q_max: Vec<f64>,
    /// Joint speed limits `(n,)`, > 0, per second.
    pub v_max: Vec<f64>,
    /// Control period in seconds: one step may move joint i by at most `v_max[i] * dt`.
    pub dt: f64,
    /// Weights `(6,)` of the pose task's rows: position (per metre) then rotation (per radian).
    pub task_weights: [f64; 6],
    /// Weight of the posture term, small so that it acts only where the pose task leaves freedom.
    pub posture_weight: f64,
    /// Damping μ on ‖dq‖², which keeps the problem well posed at singular configurations.
    pub damping: f64,
}

impl DiffIk {
    /// Checks the limits' shapes and values.
    pub fn new(
        q_min: Vec<f64>,
        q_max: Vec<f64>,
        v_max: Vec<f64>,
        dt: f64,
        task_weights: [f64; 6],
        posture_weight: f64,
        damping: f64,
    ) -> Result<Self, DiffIkError> {
        let n = q_min.len();
        if n == 0 {
            return Err(DiffIkError::value("q_min", "expected at least one joint"));
        }
        for (name, v) in [("q_max", &q_max), ("v_max", &v_max)] {
            if v.len() != n {
                return Err(DiffIkError::shape(
                    name,
                    format!("({n},)"),
                    format!("({},)", v.len()),
                ));
            }
        }
        if let Some(i) =
            (0..n).find(|&i| !(q_min[i].is_finite() && q_max[i].is_finite() && q_min[i] < q_max[i]))
        {
            return Err(DiffIkError::value(
                "q_min",
                format!(
                    "joint {i}: expected finite limits with q_min < q_max, got [{}, {}]",
                    q_min[i], q_max[i]
                ),
            ));
        }
        if let Some(i) = v_max.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(DiffIkError::value(
                "v_max",
                format!("joint {i}: expected a finite speed > 0, got {}", v_max[i]),
            ));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(DiffIkError::value(
                "dt",
                format!("expected a finite period > 0, got {dt}"),
            ));
        }
        if task_weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(DiffIkError::value(
                "task_weights",
                format!("expected finite weights >= 0, got {task_weights:?}"),
            ));
        }
        for (name, w) in [("posture_weight", posture_weight), ("damping", damping)] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(DiffIkError::value(
                    name,
                    format!("expected a finite number >= 0, got {w}"),
                ));
            }
        }
        if posture_weight + damping <= 0.0 {
            return Err(DiffIkError::value(
                "damping",
                "posture_weight + damping must be > 0, or a redundant or singular arm has no unique step",
            ));
        }
        Ok(Self {
            q_min,
            q_max,
            v_max,
            dt,
            task_weights,
            posture_weight,
            damping,
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.q_min.len()
    }

    /// Per-joint bounds `(lo, hi)` of the step from `q`: the joint range intersected with the
    /// speed limit, each clamped into `±v_max dt` so that `lo <= hi` always holds.
    pub fn step_bounds(&self, q: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let bound = |i: usize, limit: f64| {
            let s = self.v_max[i] * self.dt;
            (limit - q[i]).clamp(-s, s)
        };
        let lo = (0..q.len()).map(|i| bound(i, self.q_min[i])).collect();
        let hi = (0..q.len()).map(|i| bound(i, self.q_max[i])).collect();
        (lo, hi)
    }

    /// The joint step `(n,)` for one problem.
    ///
    /// `jac (6 * n)` is row-major `(6, n)`; `site (7)` and `target (7)` are poses
    /// `x, y, z, qw, qx, qy, qz` (unit quaternions); `q (n)` the joint positions and
    /// `posture (n)` the rest posture.
    pub fn solve(
        &self,
        jac: &[f64],
        site: &[f64],
        target: &[f64],
        q: &[f64],
        posture: &[f64],
    ) -> Result<Vec<f64>, DiffIkError> {
        let n = self.dof();
        check_len("jac", jac, 6 * n, &format!("(6, {n})"))?;
        check_len("site", site, 7, "(7,)")?;
        check_len("target", target, 7, "(7,)")?;
        check_len("q", q, n, &format!("({n},)"))?;
        check_len("posture", posture, n, &format!("({n},)"))?;
        let error = rotation::pose_error(site, target)?;
        self.solve_qp(jac, &error, q, posture)
    }

    fn solve_qp(
        &self,
        jac: &[f64],
        error: &[f64; 6],
        q: &[f64],
        posture: &[f64],
    ) -> Result<Vec<f64>, DiffIkError> {
        let n = self.dof();
        let w = &self.task_weights;
        // Hessian JᵀWJ + (w_post + μ) I, upper triangle in column-major order (Clarabel's CSC).
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::with_capacity(n * (n + 1) / 2);
        let mut nzval = Vec::with_capacity(n * (n + 1) / 2);
        colptr.push(0);
        for c in 0..n {
            for r in 0..=c {
                let mut h: f64 = (0..6).map(|k| w[k] * jac[k * n + r] * jac[k * n + c]).sum();
                if r == c {
                    h += self.posture_weight + self.damping;
                }
                rowval.push(r);
                nzval.push(h);
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, nzval);
        let lin: Vec<f64> = (0..n)
            .map(|c| {
                let task: f64 = (0..6).map(|k| w[k] * jac[k * n + c] * error[k]).sum();
                -task - self.posture_weight * (posture[c] - q[c])
            })
            .collect();
        // [I; −I] dq ≤ [hi; −lo].
        let (lo, hi) = self.step_bounds(q);
        let a = CscMatrix::new(
            2 * n,
            n,
            (0..=n).map(|c| 2 * c).collect(),
            (0..n).flat_map(|c| [c, n + c]).collect(),
            (0..n).flat_map(|_| [1.0, -1.0]).collect(),
        );
        let b: Vec<f64> = hi.iter().copied().chain(lo.iter().map(|l| -l)).collect();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .build()
            .expect("the default settings are valid");
        let mut solver = DefaultSolver::new(&p, &lin, &a, &b, &[NonnegativeConeT(2 * n)], settings)
            .map_err(|e| DiffIkError::Solver(format!("{e}")))?;
        solver.solve();
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            status => {
                return Err(DiffIkError::Solver(format!(
                    "Clarabel stopped with status {status:?}"
                )))
            }
        }
        // The interior point stays within its tolerance of the box; clamp onto it exactly.
        Ok(solver
            .solution
            .x
            .iter()
            .zip(lo.iter().zip(&hi))
            .map(|(x, (l, h))| x.clamp(*l, *h))
            .collect())
    }

    /// `solve` for N problems in parallel: `jac (N * 6 * n)`, `site (N * 7)`, `target (N * 7)`,
    /// `q (N * n)` row-major, `posture (n)` shared; writes `out (N * n)`.
    pub fn solve_batch(
        &self,
        jac: &[f64],
        site: &[f64],
        target: &[f64],
        q: &[f64],
        posture: &[f64],
        out: &mut [f64],
    ) -> Result<(), DiffIkError> {
        let n = self.dof();
        let batch = q.len() / n;
        check_len("q", q, batch * n, &format!("(N, {n})"))?;
        check_len("jac", jac, batch * 6 * n, &format!("({batch}, 6, {n})"))?;
        check_len("site", site, batch * 7, &format!("({batch}, 7)"))?;
        check_len("target", target, batch * 7, &format!("({batch}, 7)"))?;
        check_len("posture", posture, n, &format!("({n},)"))?;
        check_len("out", out, batch * n, &format!("({batch}, {n})"))?;
        let solve_row = |(i, row): (usize, &mut [f64])| -> Result<(), DiffIkError> {
            let dq = self
                .solve(
                    &jac[i * 6 * n..(i + 1) * 6 * n],
                    &site[i * 7..(i + 1) * 7],
                    &target[i * 7..(i + 1) * 7],
                    &q[i * n..(i + 1) * n],
                    posture,
                )
                .map_err(|e| e.at_row(i))?;
            row.copy_from_slice(&dq);
            Ok(())
        };
        // One problem (an env's own step) is solved in the calling thread: handing it to
        // rayon's pool costs more than the solve.
        if batch == 1 {
            return solve_row((0, out));
        }
        out.par_chunks_mut(n).enumerate().try_for_each(solve_row)
    }
}

fn check_len(name: &'static str, v: &[f64], len: usize, expected: &str) -> Result<(), DiffIkError> {
    if v.len() != len {
        return Err(DiffIkError::shape(
            name,
            format!("{expected} = {len} numbers"),
            format!("{} numbers", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(DiffIkError::value(
            name,
            format!("non-finite value at flat index {i}"),
        ));
    }
    Ok(())
}
