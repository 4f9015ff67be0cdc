//! Fingers with their tendons, stepped together: each finger's implicit step plus one soft,
//! pull-only row per tendon, solved by projected Gauss–Seidel.
//!
//! # Tendon rows
//! A row's error is the slack C = (L₀ − a) − L(q) ≥ 0 of the line, its Jacobian −∂L/∂u, its
//! impulse λ = T h ≥ 0. A taut tendon is an implicitly stepped spring–damper on C (Catto's soft
//! constraints, as the 2-D hand's contacts):
//!
//! Ċ⁺ + (β/h) C + γ λ = 0,  γ = 1 / (h (c + h k)),  β = h k / (c + h k),
//!
//! with the line's stiffness k and damping c; a slack one may take up its slack within the step
//! but no more (a speculative row). Each row's response A⁻¹Jᵀ uses the finger's factored A.
//! Fixed sweep count and order, warm start from the last step: bitwise reproducible.

use super::finger::Finger;
use super::tendon::Tendon;
use nalgebra::Vector3;

#[derive(Debug, Clone)]
struct Row {
    j: Vec<f64>,
    w: Vec<f64>,
    bias: f64,
    gamma: f64,
    inv_m: f64,
    lambda: f64,
}

/// One finger and its tendons.
#[derive(Debug, Clone)]
pub struct Rig {
    /// The finger.
    pub finger: Finger,
    /// Its tendons.
    pub tendons: Vec<Tendon>,
    /// Gravity (m/s²).
    pub gravity: Vector3<f64>,
    /// Time step h (s).
    pub h: f64,
    /// Gauss–Seidel sweeps per step.
    pub sweeps: usize,
    /// Time (s).
    pub time: f64,
    rows: Vec<Row>,
}

impl Rig {
    /// A rig from its parts; allocates every buffer the steps use.
    pub fn new(
        finger: Finger,
        tendons: Vec<Tendon>,
        gravity: Vector3<f64>,
        h: f64,
        sweeps: usize,
    ) -> Self {
        let d = finger.dof();
        let rows = tendons
            .iter()
            .map(|_| Row {
                j: vec![0.0; d],
                w: vec![0.0; d],
                bias: 0.0,
                gamma: 0.0,
                inv_m: 0.0,
                lambda: 0.0,
            })
            .collect();
        Rig {
            finger,
            tendons,
            gravity,
            h,
            sweeps,
            time: 0.0,
            rows,
        }
    }

    /// Advances by one step h.
    pub fn step(&mut self) {
        let h = self.h;
        self.finger.prepare(h, self.gravity);
        let d = self.finger.dof();
        for (row, t) in self.rows.iter_mut().zip(&self.tendons) {
            t.jacobian(&self.finger, &mut row.j);
            row.j.iter_mut().for_each(|x| *x = -*x);
            row.w.copy_from_slice(&row.j);
            self.finger.solve(&mut row.w);
            let slack = t.rest_length - t.shortening - t.length(&self.finger);
            let (k, c) = (t.stiffness(), t.spec.line_damping);
            if slack > 0.0 {
                row.bias = slack / h;
                row.gamma = 0.0;
            } else {
                let den = c + h * k;
                row.bias = h * k / den * slack / h;
                row.gamma = 1.0 / (h * den);
            }
            let jw: f64 = row.j.iter().zip(&row.w).map(|(a, b)| a * b).sum();
            row.inv_m = 1.0 / (jw + row.gamma);
            // Warm start: last step's impulse.
            let l = row.lambda.max(0.0);
            row.lambda = l;
            for i in 0..d {
                self.finger.u[i] += row.w[i] * l;
            }
        }
        for _ in 0..self.sweeps {
            for row in self.rows.iter_mut() {
                let vel: f64 = row.j.iter().zip(&self.finger.u).map(|(a, b)| a * b).sum();
                let old = row.lambda;
                let new = (old - (vel + row.bias + row.gamma * old) * row.inv_m).max(0.0);
                row.lambda = new;
                let dl = new - old;
                for i in 0..d {
                    self.finger.u[i] += row.w[i] * dl;
                }
            }
        }
        for (row, t) in self.rows.iter().zip(self.tendons.iter_mut()) {
            t.tension = row.lambda / h;
        }
        self.finger.integrate(h);
        self.time += h;
    }
}
