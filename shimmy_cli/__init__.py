"""shimmy: nonlinear dynamics of a towed caster wheel (wheel shimmy)."""

__version__ = "0.4.0"
