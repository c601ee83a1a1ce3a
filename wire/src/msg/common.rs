//! What every message shares: its version, the defaults and checks of its fields.

/// The version of every message defined here (2: lease ids and signatures, typed state).
pub const VERSION: u32 = 2;

pub(crate) fn v_default() -> u32 {
    VERSION
}

/// For `skip_serializing_if`: a flag left out when it is not set.
#[allow(clippy::trivially_copy_pass_by_ref)] // serde passes a reference
pub(crate) fn is_false(b: &bool) -> bool {
    !*b
}

/// An optional number which, when present, must be a number: `null` is refused. serde_json
/// writes a NaN or an infinity as `null`; read as "not given", a NaN speed would move the
/// robot at the default speed. Fields using it are left out when `None`.
pub(crate) fn number_if_present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    <f64 as serde::Deserialize>::deserialize(d).map(Some)
}
