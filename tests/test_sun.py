import math

import numpy as np
import pytest

from demshade.errors import InputError
from demshade.sun import Sun, disc_fraction_above, equal_area_offsets, sincosd


def test_equal_area_rays_split_the_disc_evenly():
    u = equal_area_offsets(10)
    assert np.all(np.diff(u) > 0) and u[0] > -1 and u[-1] < 1
    np.testing.assert_allclose(u, -u[::-1], atol=1e-12)
    # the disc area below each ray is (k + 0.5) / n
    np.testing.assert_allclose(1 - disc_fraction_above(u, 0.0, 2.0), (np.arange(10) + 0.5) / 10,
                               atol=1e-12)


def test_disc_fraction_limits():
    assert disc_fraction_above(-1.0, 0.0, 1.0) == 1.0
    assert disc_fraction_above(1.0, 0.0, 1.0) == 0.0
    assert disc_fraction_above(0.0, 0.0, 1.0) == pytest.approx(0.5)


def test_rays_below_horizon_are_dropped_and_past_zenith_folded():
    s = Sun(30.0, 0.0, 1.0)
    groups = s.ray_groups(10)
    assert sum(g.tan_alt.size for g in groups) == 5
    # a sun at the zenith: its rays spread over the disc in two dimensions (see
    # tests/test_model_edges.py), all of them above the horizon, on several azimuths
    z = Sun(30.0, 90.0, 1.0).ray_groups(10)
    assert len(z) > 2 and sum(g.tan_alt.size for g in z) == 10
    assert all(np.all(g.tan_alt > 0) for g in z)


@pytest.mark.parametrize("az", [-10, 360, 725])
def test_azimuth_wraps(az):
    assert 0 <= Sun(az, 10).azimuth < 360
    assert Sun(az, 10).azimuth == pytest.approx(az % 360)


@pytest.mark.parametrize("bad", [dict(altitude=95), dict(altitude=-100), dict(sun_diameter=-1),
                                 dict(azimuth=math.nan)])
def test_bad_sun_is_an_input_error(bad):
    with pytest.raises(InputError):
        Sun(**bad)


def test_sincosd_is_exact_and_symmetric():
    assert sincosd(90) == (1.0, 0.0)
    assert sincosd(180) == (0.0, -1.0)
    for x in (3.0, 17.5, 44.0, 60.0):
        s, c = sincosd(x)
        s2, c2 = sincosd(90 - x)
        assert (s, c) == (c2, s2)
        assert s == pytest.approx(math.sin(math.radians(x)), abs=1e-15)
