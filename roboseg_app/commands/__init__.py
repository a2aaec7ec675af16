"""Sub-commands of the ``roboseg`` console script; each module exposes ``register(subparsers)``."""
