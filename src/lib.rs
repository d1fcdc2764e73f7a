//! Umbrella package: owns examples/, benches/ and tests/.
