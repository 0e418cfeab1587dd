"""Named integer modes shared by the Python launchers and the kernels (no magic ints in kernels)."""

import warp as wp

# Optical models: warpvol.models names the constant of each row (warpvol.models.code(name))
MODEL_EMISSION_ABSORPTION = wp.constant(0)
MODEL_ABSORPTION = wp.constant(1)
MODEL_EMISSION = wp.constant(2)
MODEL_SCATTERING = wp.constant(3)
MODEL_MIP = wp.constant(4)
MODEL_MINIP = wp.constant(5)
MODEL_AVERAGE = wp.constant(6)
MODEL_ISOSURFACE = wp.constant(7)
MODEL_ADDITIVE = wp.constant(8)
MODEL_ATTENUATED_MIP = wp.constant(9)
MODEL_MIDA = wp.constant(10)


# Reconstruction filters
INTERP_TRILINEAR = wp.constant(0)
INTERP_NEAREST = wp.constant(1)
INTERPOLATIONS = {"trilinear": INTERP_TRILINEAR, "nearest": INTERP_NEAREST}
#: interpolation="trilinear" of a labels volume: per-label indicator interpolation (sampling.sample_label)
INTERP_LABELS = wp.constant(2)

# Classification order
CLASS_POST = wp.constant(0)
CLASS_PRE = wp.constant(1)
CLASS_PREINTEGRATED = wp.constant(2)
CLASSIFICATIONS = {"post": CLASS_POST, "pre": CLASS_PRE, "preintegrated": CLASS_PREINTEGRATED}

# Compositing order
COMPOSITE_FRONT_TO_BACK = wp.constant(0)
COMPOSITE_BACK_TO_FRONT = wp.constant(1)
COMPOSITINGS = {"front_to_back": COMPOSITE_FRONT_TO_BACK, "back_to_front": COMPOSITE_BACK_TO_FRONT}

# Gradient estimators
GRADIENT_CENTRAL = wp.constant(0)
GRADIENT_FORWARD = wp.constant(1)
#: central differences at the cell's voxels, interpolated at the sample (sampling.gradient_interpolated)
GRADIENT_INTERPOLATED = wp.constant(2)
#: the same, read from a per-voxel gradient volume built once (kernels.gradient_volume)
GRADIENT_CACHED = wp.constant(3)
GRADIENTS = {"central": GRADIENT_CENTRAL, "forward": GRADIENT_FORWARD, "interpolated": GRADIENT_INTERPOLATED,
             "cached": GRADIENT_CACHED}

# Empty-space skipping tests
SKIP_NONE = wp.constant(0)
SKIP_EMPTY_FLAGS = wp.constant(1)  # skip cells flagged transparent (or, for iso, not containing the level)
SKIP_MIP = wp.constant(2)  # skip cells whose max cannot raise the running max
SKIP_MINIP = wp.constant(3)  # skip cells whose min cannot lower the running min

# Optical depth per unit distance standing for a = 1 (keep equal to transfer.OPAQUE_OPTICAL_DEPTH)
OPAQUE_OPTICAL_DEPTH = wp.constant(1.0e6)

# Ray-marching constants (named so that kernels and launchers agree on them)
#: Early-termination threshold meaning "never terminate": opacity never reaches 2
NO_TERMINATION = wp.constant(2.0)
#: A distance beyond any ray's end (world units), e.g. "no macro-cell exit ahead"
INFINITE_DISTANCE = wp.constant(1.0e30)
#: Optical depth after which a shadow ray stops: exp(-30) < 1e-13 of the light is left
SHADOW_DEPTH_CUTOFF = wp.constant(30.0)
#: Relative margin keeping a macro-cell skip on the safe (non-skipping) side of rounding
SKIP_MARGIN = wp.constant(1.0e-5)
#: Bisection steps refining an isosurface crossing (the numpy reference's BISECTION_STEPS)
BISECTION_STEPS = wp.constant(12)

