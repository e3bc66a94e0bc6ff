//! The registry of rendering modes: one line per mode that casts rays, `file => Variant(Type)`
//! for the fold in `integrators/<file>.rs`, its [`crate::scene::Mode`] and
//! [`crate::plan::Integrator`] variant, and the type implementing
//! [`crate::integrators::RayIntegrator`]. The file name is the mode's name in scenes and on the
//! command line; the first line is the default mode. `slice` casts no rays ([`crate::slice`])
//! and comes after the list.
//!
//! Everything that lists the modes is generated from this one list: the module declarations
//! ([`crate::integrators`]), `Mode` with its names, parsing and help text ([`crate::scene`]),
//! and `Integrator` with the one dispatch on the mode, `for_each_mode!`, and the construction
//! of a frame's integrator ([`crate::plan`]).

/// `ray_modes!(generator)` invokes `generator! { file => Variant(Type), … }` with the list
/// (tokens after the generator's name come first, so a generator that defines a macro can be
/// handed a `$`).
macro_rules! ray_modes {
    ($generator:ident $($pre:tt)*) => {
        $generator! { $($pre)*
            dvr => Dvr(Dvr),
            tf2d => Tf2d(Tf2d),
            iso => Iso(Iso),
            clearview => Clearview(ClearView),
            mip => Mip(Mip),
        }
    };
}
pub(crate) use ray_modes;

#[cfg(test)]
mod tests {
    use crate::scene::Mode;

    /// The names the registry generates are the ones scenes (serde) and the command line
    /// (`FromStr`) read, and the help line and the error for an unknown name list them all.
    #[test]
    fn names_agree_everywhere() {
        let names: Vec<&str> = Mode::ALL.iter().map(|m| m.name()).collect();
        assert_eq!(names.first(), Some(&Mode::default().name()));
        assert_eq!(names.last(), Some(&"slice"));
        for &m in Mode::ALL {
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{}\"", m.name()));
            assert_eq!(serde_json::from_str::<Mode>(&json).unwrap(), m);
            assert_eq!(m.name().parse::<Mode>(), Ok(m));
        }
        let help = format!("Mode: {} [default: {}].", names.join(" | "), names[0]);
        assert_eq!(Mode::HELP, help);
        let unknown = format!("unknown mode `nope` ({})", names.join("|"));
        assert_eq!("nope".parse::<Mode>(), Err(unknown));
    }
}
