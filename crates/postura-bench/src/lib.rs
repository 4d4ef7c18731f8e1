//! Benchmarks and figures of Postura (not published): the cube-stacking problem of paper
//! Sec. VI-A ([`cubes`]), the posture-generation benchmark of Sec. VI-B ([`bench_postures`]),
//! their plots ([`plot`]) and the lookup of the shared benchmark data ([`shared`]).

pub mod bench_postures;
pub mod cubes;
pub mod cubes_plot;
pub mod plot;
pub mod shared;
