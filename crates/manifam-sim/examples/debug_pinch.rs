use manifam_sim::hand2d::chain::{Chain, ChainSpec};
use manifam_sim::hand2d::world::{Contact, Drive, Rod, World};
use nalgebra::Vector2;
fn main() {
    let l = 0.09;
    let gap = 0.011;
    let finger = |x: f64, angle: f64| Chain::new(ChainSpec { base: [x, 0.0], base_angle: angle, length: l, segments: 6, ei: 7e-4, linear_density: 1e-4, thickness: 0.014, damping_time: 0.02, rest_curvature: 0.0 });
    let drive = |tx: f64| Drive { target: Vector2::new(tx, 0.0), target_vel: Vector2::zeros(), stiffness: 500.0, damping: 5.0, max_force: 0.064 };
    let rod = Rod { pos: Vector2::zeros(), angle: std::f64::consts::FRAC_PI_2, vel: Vector2::zeros(), omega: 0.0, mass: 0.005, inertia: 2e-6, half_length: 0.03, radius: 0.004 };
    let mut w = World::new(vec![finger(-gap - l, 0.0), finger(gap + l, std::f64::consts::PI)], vec![0.007; 2], vec![Some(drive(0.05)), Some(drive(-0.05))], rod, Vector2::new(0.0, -9.81), None, Contact { stiffness: 2000.0, damping: 1.0, friction: 0.5, margin: 0.001 }, 0.001, 10);
    for i in 0..50 {
        w.step();
        if i % 10 == 0 {
            println!("rows {} rod {:?} tips {:?} {:?} gap {} {}", w.active_rows(), w.rod.pos, w.fingers[0].tip(), w.fingers[1].tip(), w.finger_rod_gap(0), w.finger_rod_gap(1));
            println!("  contacts {:?}", w.contact_points());
        }
    }
}
