//! A step of the 3-D world allocates nothing: every buffer is made when the world is built.
//! Counted with a counting global allocator (this test binary only).

use manifam_sim::hand3d::finger::Finger;
use manifam_sim::hand3d::reference;
use manifam_sim::hand3d::tendon::Tendon;
use manifam_sim::hand3d::world::{ContactParams, Cuboid, FingerUnit, Plane, World};
use nalgebra::{UnitQuaternion, Vector3};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn stepping_a_world_with_tendons_and_contacts_allocates_nothing() {
    let n = manifam_sim::hand3d::PRODUCTION_SEGMENTS;
    let unit = |x: f64, beta: f64| {
        let f = Finger::new(reference::finger(
            n,
            Vector3::new(x, -0.0215, 0.0),
            UnitQuaternion::identity(),
        ));
        let tendons = (0..3)
            .map(|k| {
                let mut t = Tendon::new(
                    reference::tendon(beta + 2.0 * std::f64::consts::PI * k as f64 / 3.0),
                    &f,
                );
                t.shortening = if k == 0 { 0.015 } else { -0.01 };
                t
            })
            .collect();
        FingerUnit {
            finger: f,
            tendons,
            radius: reference::RADIUS,
        }
    };
    let half = Vector3::new(0.06, 0.01, 0.01);
    let mut w = World::new(
        // Two fingers bending towards the cuboid, 2 mm apart.
        vec![unit(0.0, 1.2), unit(0.022, 1.9)],
        Cuboid {
            pos: Vector3::new(0.0, 0.0, half.z),
            rot: UnitQuaternion::identity(),
            vel: Vector3::zeros(),
            omega: Vector3::zeros(),
            mass: 0.03,
            half,
        },
        Some(0.0),
        Vector3::new(0.0, 0.0, -9.81),
        ContactParams {
            finger_stiffness: 2000.0,
            finger_damping: 2.0,
            finger_friction: 0.8,
            platform_stiffness: 2.0e4,
            platform_damping: 5.0,
            platform_friction: 0.4,
            self_friction: 1.0,
            margin: 0.001,
        },
        1e-3,
        12,
    );
    w.set_palm(vec![Plane {
        point: Vector3::new(0.0, 0.0, -0.001),
        normal: Vector3::z(),
    }]);
    // Warm up until the fingers press on the cuboid, then count.
    let mut cuboid_contacts = 0;
    for _ in 0..300 {
        w.step();
        cuboid_contacts = cuboid_contacts.max(w.finger_contacts());
    }
    assert!(cuboid_contacts > 0, "the fingers never reached the cuboid");
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..200 {
        w.step();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "{} allocations in 200 steps",
        after - before
    );
}
