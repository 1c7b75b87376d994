"""Navigation physics: Earth model, attitude algebra, strapdown mechanization, IMU and ranging
error models. Everything here is float64 (see :func:`jaxnav.nav.earth.require_x64`)."""
