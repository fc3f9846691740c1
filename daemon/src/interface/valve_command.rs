//! The command of one finger's valve pair. It is the K1/K2 interlock: the type has no value with both
//! valves open, so no code path — controller, safety override or driver — can ask for it.

/// What the K1 (supply) and K2 (vent) valves of one finger do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ValveCommand {
    /// Both closed: the chamber holds its air.
    #[default]
    Hold,
    /// K1 open, K2 closed: the chamber fills from the supply.
    Fill,
    /// K1 closed, K2 open: the chamber vents to atmosphere.
    Vent,
}

impl ValveCommand {
    /// Whether K1 (supply) is open.
    pub fn k1(self) -> bool {
        self == Self::Fill
    }

    /// Whether K2 (vent) is open.
    pub fn k2(self) -> bool {
        self == Self::Vent
    }
}
