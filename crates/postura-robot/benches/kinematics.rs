//! Talos (talos_reduced.urdf, free-flyer): forward kinematics, all joint Jacobians,
//! inverse statics with 4 external wrenches, and the torque Jacobian (w.r.t. q and the
//! wrenches). Run: `cargo bench -p postura-robot --bench kinematics`.
//! Pinocchio on this machine class (from Python): FK 1.2 µs, joint Jacobians 1.9 µs,
//! static torques with external forces 4.4 µs, their derivatives 17 µs.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, Vector3};
use postura_robot::{shared_data_for_tests, Data, ExternalWrench, LoadOptions, Model};

fn bench(c: &mut Criterion) {
    let Some(urdf) = shared_data_for_tests("robots/talos_data/robots/talos_reduced.urdf") else {
        return;
    };
    let model = Model::from_urdf_file(&urdf, &LoadOptions::default()).expect("Talos loads");
    let mut data = Data::new(&model);
    let mut x = model.neutral_configuration();
    x[0..3].copy_from_slice(&[0.1, -0.2, 1.0]);
    let r = postura_robot::spatial::exp_so3(&Vector3::new(0.3, -0.2, 0.5));
    x[3..12].copy_from_slice(r.as_slice());
    for (j, info) in model.joints().iter().enumerate() {
        let (lo, hi) = (info.lower.max(-2.0), info.upper.min(2.0));
        x[12 + j] = lo + (hi - lo) * (0.3 + 0.4 * ((j as f64 * 0.37).sin().abs()));
    }
    let names = [
        "left_sole_link",
        "right_sole_link",
        "gripper_left_base_link",
        "gripper_right_base_link",
    ];
    let wrenches: Vec<ExternalWrench> = names
        .iter()
        .enumerate()
        .map(|(i, n)| ExternalWrench {
            link: model.link_index(n).unwrap(),
            point: Vector3::new(0.01 * i as f64, 0.02, -0.01),
            force: Vector3::new(10.0, -5.0 + i as f64, 200.0),
            couple: Vector3::new(1.0, 2.0, -0.5),
        })
        .collect();
    let nv = model.nv();
    let mut dq = DMatrix::zeros(nv, nv);
    let mut dw = DMatrix::zeros(nv, 9 * wrenches.len());

    let mut g = c.benchmark_group("talos");
    g.bench_function("forward_kinematics", |b| {
        b.iter(|| model.forward_kinematics(&mut data, black_box(&x)).unwrap())
    });
    g.bench_function("fk_and_joint_jacobians", |b| {
        b.iter(|| {
            model.forward_kinematics(&mut data, black_box(&x)).unwrap();
            model.compute_joint_jacobians(&mut data).unwrap();
        })
    });
    g.bench_function("fk_and_static_torques_4_wrenches", |b| {
        b.iter(|| {
            model.forward_kinematics(&mut data, black_box(&x)).unwrap();
            black_box(
                model
                    .static_torques(&mut data, black_box(&wrenches))
                    .unwrap()[7],
            );
        })
    });
    g.bench_function("fk_and_torque_jacobian_4_wrenches", |b| {
        b.iter(|| {
            model.forward_kinematics(&mut data, black_box(&x)).unwrap();
            model
                .static_torques_jacobian(
                    &mut data,
                    black_box(&wrenches),
                    dq.as_view_mut(),
                    dw.as_view_mut(),
                )
                .unwrap();
            black_box(dq[(7, 7)]);
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
