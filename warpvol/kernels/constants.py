"""Named integer modes shared by the Python launchers and the kernels (no magic ints in kernels)."""

import warp as wp

# Optical models (docs/conventions.md table)
MODEL_EMISSION_ABSORPTION = wp.constant(0)
MODEL_ABSORPTION = wp.constant(1)
MODEL_EMISSION = wp.constant(2)
MODEL_SCATTERING = wp.constant(3)
MODEL_MIP = wp.constant(4)
MODEL_MINIP = wp.constant(5)
MODEL_AVERAGE = wp.constant(6)
MODEL_ISOSURFACE = wp.constant(7)

MODELS = {
    "emission_absorption": 0,
    "absorption": 1,
    "emission": 2,
    "scattering": 3,
    "mip": 4,
    "minip": 5,
    "average": 6,
    "isosurface": 7,
}

# Reconstruction filters
INTERP_TRILINEAR = wp.constant(0)
INTERP_NEAREST = wp.constant(1)
INTERPOLATIONS = {"trilinear": 0, "nearest": 1}

# Classification order
CLASS_POST = wp.constant(0)
CLASS_PRE = wp.constant(1)
CLASS_PREINTEGRATED = wp.constant(2)
CLASSIFICATIONS = {"post": 0, "pre": 1, "preintegrated": 2}

# Compositing order
COMPOSITE_FRONT_TO_BACK = wp.constant(0)
COMPOSITE_BACK_TO_FRONT = wp.constant(1)
COMPOSITINGS = {"front_to_back": 0, "back_to_front": 1}

# Gradient estimators
GRADIENT_CENTRAL = wp.constant(0)
GRADIENT_FORWARD = wp.constant(1)
GRADIENTS = {"central": 0, "forward": 1}

# Empty-space skipping tests
SKIP_NONE = wp.constant(0)
SKIP_EMPTY_FLAGS = wp.constant(1)  # skip cells flagged transparent (or, for iso, not containing the level)
SKIP_MIP = wp.constant(2)  # skip cells whose max cannot raise the running max
SKIP_MINIP = wp.constant(3)  # skip cells whose min cannot lower the running min

# Optical depth per unit distance standing for a = 1 (keep equal to transfer.OPAQUE_OPTICAL_DEPTH)
OPAQUE_OPTICAL_DEPTH = wp.constant(1.0e6)
