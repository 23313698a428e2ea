use granflow_core::calibrate::*;
use granflow_core::collision::*;
use granflow_core::contact::{material::*, *};
fn main() {
    let m = sphere_mass(0.01, 1000.0) / 2.0;
    for e in [0.6, 0.4, 0.1] {
        let l = calibrate(Linear::new(1e4, 0.0).unwrap(), m, 0.6, Tension::Allowed, e).unwrap();
        let h4 = calibrate(Hertz::new(1e6, 0.0, 0.25).unwrap(), m, 0.6, Tension::Allowed, e).unwrap();
        let h2 = calibrate(Hertz::new(1e6, 0.0, 0.5).unwrap(), m, 0.6, Tension::Allowed, e).unwrap();
        println!("{e}: {:.6} {:.6} {:.6} {:?}", l.c, h4.c, h2.c, h2.method);
        let p = calibrate(PowerLaw::new(1e4, 0.0, 1.0, 0.0).unwrap(), m, 0.6, Tension::Allowed, e).unwrap();
        println!("   power-lin {:.10} vs {:.10}", p.c, l.c);
    }
    let t = std::time::Instant::now();
    let r = Collision::new(Hertz::new(1e6, 75.26, 0.5).unwrap(), m, 0.6, Tension::Allowed).unwrap().solve(Method::default(), false).unwrap();
    println!("{:?} {:?}", r, t.elapsed());
    let r = Collision::new(Linear::new(1e4, 0.52).unwrap(), m, 0.6, Tension::Allowed).unwrap().solve(Method::default(), false).unwrap();
    println!("lin e {} exact {} tc {:?} exact {:?}", r.restitution, linear_restitution(0.52, m, 1e4), r.contact_time, linear_contact_time(0.52,m,1e4));
    let r = Collision::new(Linear::new(1e4, 0.52).unwrap(), m, 0.6, Tension::Allowed).unwrap().solve(Method::FixedStep{dt: 5.08e-4/50.0}, false).unwrap();
    println!("lin fixed e {} tc {:?}", r.restitution, r.contact_time);
    // overdamped
    let r = Collision::new(Linear::new(1e4, 100.0).unwrap(), m, 0.6, Tension::Allowed).unwrap().solve(Method::default(), false).unwrap();
    println!("overdamped {:?} steps {}", r.outcome, r.steps);
    for v in [1e-5, 1e-3, 0.1, 10.0] {
        let r = Collision::new(Hertz::new(1e6, 5.80, 0.25).unwrap(), m, v, Tension::Allowed).unwrap().solve(Method::default(), false).unwrap();
        let r2 = Collision::new(Hertz::new(1e6, 5.80, 0.25).unwrap(), m, v, Tension::Clamped).unwrap().solve(Method::default(), false).unwrap();
        println!("v {v}: e {:.12} steps {} clamped {:.12}", r.restitution, r.steps, r2.restitution);
    }
    // ice
    let k = 2f64.sqrt()/3.0*9.1e9*0.005f64.sqrt()/(1.0-0.28*0.28);
    let mi = sphere_mass(0.01, 920.0)/2.0;
    let c = damping_from_a(2.35e-5, k);
    let vs = granflow_core::reference::ramirez_v_star(2.35e-5, k, mi);
    println!("vstar {vs}");
    for v in [1e-6, 1e-5,1e-4, 1e-3, 2e-3, 1e-2, 5e-2, 0.1] {
        let e = restitution(Hertz::new(k, c, 0.5).unwrap(), mi, v, Tension::Allowed).unwrap();
        println!("ice v={v} e={e:.6} bridges={:.6} ramirez={:.6} 1-e={:.4e} lead={:.4e}", granflow_core::reference::bridges_ice(v*100.0), granflow_core::reference::ramirez_series(v, vs), 1.0-e, (v/vs).powf(0.2));
    }
}
