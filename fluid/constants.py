"""Physical constants shared by the fluid, the coupling, the DEM scenes and the cases: each is
defined here once and imported where it is needed."""

# Magnitude of the gravitational acceleration (m/s^2).  A case points it along its own frame
# (e.g. the channel frame, x down the bed slope: g (sin theta, 0, -cos theta)).
GRAVITY_M_S2 = 9.81
