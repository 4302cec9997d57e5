"""Composite: a shadow map multiplied onto imagery on the imagery's grid."""

import numpy as np
import pytest
import rasterio
from PIL import Image
from rasterio.enums import ColorInterp, Resampling
from rasterio.transform import from_origin
from rasterio.warp import reproject

from demshade.cli.main import cli
from demshade.composite import composite_file, shadow_factor

from conftest import listdir_clean, shared, write_tif


def _shadow(tmp_path, runner, dem, *args, name="s.tif"):
    out = tmp_path / name
    res = runner.invoke(cli, ["shade", shared(dem), "-o", str(out), "-e", "15", *args])
    assert res.exit_code == 0, res.output
    return str(out)


def _warped(shadow, imagery, resampling=Resampling.bilinear):
    with rasterio.open(shadow) as s, rasterio.open(imagery) as i:
        dst = np.full((i.height, i.width), np.nan, dtype="float32")
        reproject(rasterio.band(s, 1), dst, dst_transform=i.transform, dst_crs=i.crs,
                  resampling=resampling, src_nodata=s.nodata, dst_nodata=np.nan)
        scale = 254.0 if s.dtypes[0] == "uint8" else 1.0
        return dst / scale


@pytest.mark.parametrize("dem,img", [("rmnp_dem.tif", "rmnp_rgb.tif"),
                                     ("storml_elev_nodata.tif", "storml_landsat_b6b5b4.tif")])
def test_real_pairs_keep_the_imagery_and_multiply(tmp_path, runner, dem, img):
    shadow = _shadow(tmp_path, runner, dem)
    imagery = shared(img)
    out = tmp_path / "c.tif"
    res = runner.invoke(cli, ["composite", shadow, imagery, "-o", str(out)])
    assert res.exit_code == 0, res.output
    with rasterio.open(imagery) as i, rasterio.open(out) as o:
        assert (o.crs, o.transform, o.shape, o.count) == (i.crs, i.transform, i.shape, i.count)
        assert o.dtypes == i.dtypes and o.nodata == i.nodata
        assert o.colorinterp == i.colorinterp
        src = i.read()
        got = o.read()
        nd = i.nodata
    s = _warped(shadow, imagery)
    f = np.where(np.isnan(s), 1.0, np.clip(s, 0, 1))
    hole = src == nd
    assert np.array_equal(got[hole], src[hole])                  # nodata stays nodata
    assert not np.any((got == nd) & ~hole)                       # nothing new becomes nodata
    want = np.rint(src * f[None]).astype(float)
    ok = ~hole & (want != nd)
    assert np.abs(got[ok] - want[ok]).max() <= 1
    assert (got[ok] < src[ok]).mean() > 0.05                     # shadows actually darken


def test_dark_shadow_never_writes_the_nodata_value(tmp_path, runner):
    # the sun below the horizon: every valid uint16 pixel goes to 0 = nodata unless moved off it
    shadow = _shadow(tmp_path, runner, "storml_elev_nodata.tif", "-e", "-10")
    imagery = shared("storml_landsat_b6b5b4.tif")
    composite_file(shadow, imagery, str(tmp_path / "c.tif"))
    with rasterio.open(imagery) as i, rasterio.open(tmp_path / "c.tif") as o:
        src, got = i.read(), o.read()
    s = _warped(shadow, imagery)
    inside = ~np.isnan(s)[None].repeat(3, 0) & (src != 0)
    assert np.all(got[inside] == 1)
    # --min-light floors the multiplier
    composite_file(shadow, imagery, str(tmp_path / "m.tif"), min_light=0.3)
    with rasterio.open(tmp_path / "m.tif") as o:
        got = o.read()
    assert np.abs(got[inside] - np.rint(src[inside] * 0.3)).max() <= 1


def _const_pair(tmp_path, value, dtype="float32"):
    shadow = write_tif(tmp_path / "k.tif", np.full((20, 20), value, dtype=dtype),
                       crs="EPSG:32612", transform=from_origin(500000, 5000000, 30, 30))
    rgba = np.stack([np.full((10, 10), 200, "uint8"), np.full((10, 10), 100, "uint8"),
                     np.full((10, 10), 50, "uint8"), np.full((10, 10), 255, "uint8")])
    rgba[3, :2] = 0
    img = tmp_path / "rgba.tif"
    with rasterio.open(img, "w", driver="GTiff", width=10, height=10, count=4, dtype="uint8",
                       crs="EPSG:32612", transform=from_origin(500100, 4999900, 40, 40),
                       photometric="RGB", alpha="YES") as ds:
        ds.write(rgba)
        ds.colorinterp = [ColorInterp.red, ColorInterp.green, ColorInterp.blue,
                          ColorInterp.alpha]
    return shadow, str(img), rgba


def test_gamma_and_alpha(tmp_path):
    shadow, img, rgba = _const_pair(tmp_path, 0.25)
    composite_file(shadow, img, str(tmp_path / "g.tif"), gamma=2.2)
    with rasterio.open(tmp_path / "g.tif") as o:
        got = o.read()
        assert o.colorinterp[3] == ColorInterp.alpha
    assert np.array_equal(got[3], rgba[3])  # alpha untouched
    f = 0.25 ** (1 / 2.2)
    assert np.array_equal(got[:3], np.rint(rgba[:3] * f).astype("uint8"))


def test_stretch_uses_the_shadows_own_range():
    s = np.array([0.2, 0.4, 0.6, np.nan])
    assert np.allclose(shadow_factor(s, stretch=True, smin=0.2, smax=0.6), [0, 0.5, 1, 1])
    assert np.allclose(shadow_factor(s, min_light=0.5), [0.6, 0.7, 0.8, 1])


def test_uint8_shadow_is_read_as_intensity(tmp_path, runner):
    a = _shadow(tmp_path, runner, "rmnp_dem.tif", name="f.tif")
    b = _shadow(tmp_path, runner, "rmnp_dem.tif", "--dtype", "uint8", name="b.tif")
    img = shared("rmnp_rgb.tif")
    composite_file(a, img, str(tmp_path / "ca.tif"))
    composite_file(b, img, str(tmp_path / "cb.tif"))
    with rasterio.open(tmp_path / "ca.tif") as x, rasterio.open(tmp_path / "cb.tif") as y:
        assert np.abs(x.read().astype(int) - y.read().astype(int)).max() <= 2


@pytest.mark.parametrize("ext,mode", [(".png", "RGBA"), (".jpg", "RGB"), (".webp", "RGBA")])
def test_image_outputs(tmp_path, runner, ext, mode):
    shadow = _shadow(tmp_path, runner, "rmnp_dem.tif")
    out = tmp_path / f"c{ext}"
    res = runner.invoke(cli, ["composite", shadow, shared("rmnp_rgb.tif"), "-o", str(out),
                              "--stretch", "--min-light", "0.2"])
    assert res.exit_code == 0, res.output
    with rasterio.open(shared("rmnp_rgb.tif")) as i:
        size = (i.width, i.height)
    im = Image.open(out)
    assert im.size == size and im.mode == mode
    # uint16 imagery is stretched to 8 bits
    shadow = _shadow(tmp_path, runner, "storml_elev_nodata.tif", name="s2.tif")
    composite_file(shadow, shared("storml_landsat_b6b5b4.tif"), str(tmp_path / f"u{ext}"))
    im = np.asarray(Image.open(tmp_path / f"u{ext}").convert("RGB"))
    assert im.max() > 200 and im.shape[2] == 3


def test_shade_over_equals_shade_then_composite(tmp_path, runner):
    img = shared("rmnp_rgb.tif")
    res = runner.invoke(cli, ["shade", shared("rmnp_dem.tif"), "-o", str(tmp_path / "o.tif"),
                              "-e", "15", "--over", img, "--min-light", "0.1"])
    assert res.exit_code == 0, res.output
    shadow = _shadow(tmp_path, runner, "rmnp_dem.tif")
    composite_file(shadow, img, str(tmp_path / "two.tif"), min_light=0.1)
    with rasterio.open(tmp_path / "o.tif") as a, rasterio.open(tmp_path / "two.tif") as b:
        assert np.array_equal(a.read(), b.read())
    assert listdir_clean(tmp_path) == sorted(["o.tif", "s.tif", "two.tif"])


@pytest.mark.parametrize("case", ["missing", "ext", "nocrs", "exists", "minlight"])
def test_composite_errors(tmp_path, runner, case):
    shadow = _shadow(tmp_path, runner, "rmnp_dem.tif")
    img = shared("rmnp_rgb.tif")
    out = str(tmp_path / "c.tif")
    args = ["composite", shadow, img, "-o", out]
    code = 1
    if case == "missing":
        args[2] = str(tmp_path / "nope.tif")
    elif case == "ext":
        args[4] = str(tmp_path / "c.bmp")
    elif case == "nocrs":
        args[1] = write_tif(tmp_path / "n.tif", np.ones((5, 5), "float32"), crs=None)
    elif case == "exists":
        open(out, "w").close()
    elif case == "minlight":
        args += ["--min-light", "2"]
        code = 2
    res = runner.invoke(cli, args)
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    assert len([x for x in res.output.splitlines() if x.startswith("Error")]) == 1
    if case != "exists":
        assert not (tmp_path / "c.tif").exists()


def test_shade_over_missing_imagery_fails_before_shading(tmp_path, runner, monkeypatch):
    import demshade.api

    def never(*a, **k):
        raise AssertionError("shaded before checking the imagery")

    monkeypatch.setattr(demshade.api, "shade_file", never)
    res = runner.invoke(cli, ["shade", shared("rmnp_dem.tif"), "-o", str(tmp_path / "o.tif"),
                              "--over", str(tmp_path / "none.tif")])
    assert res.exit_code == 1 and "no such file" in res.output
    assert listdir_clean(tmp_path) == []


def test_internal_mask_is_kept(tmp_path):
    shadow, _, _ = _const_pair(tmp_path, 0.5)
    img = tmp_path / "masked.tif"
    rgb = np.full((3, 10, 10), 100, "uint8")
    mask = np.full((10, 10), 255, "uint8")
    mask[:3, :3] = 0
    with rasterio.Env(GDAL_TIFF_INTERNAL_MASK=True), \
            rasterio.open(img, "w", driver="GTiff", width=10, height=10, count=3,
                          dtype="uint8", crs="EPSG:32612", photometric="RGB",
                          transform=from_origin(500100, 4999900, 40, 40)) as ds:
        ds.write(rgb)
        ds.write_mask(mask)
    composite_file(shadow, str(img), str(tmp_path / "o.tif"))
    with rasterio.open(tmp_path / "o.tif") as o:
        assert np.array_equal(o.dataset_mask(), mask)
        assert (o.read()[:, 5:, 5:] == 50).all()


# -- imagery that the shadows do not reach (#12 class 7) -------------------------------------
def _moved_imagery(tmp_path, name, dx_pixels, crs=None):
    """sample_data's rmnp imagery moved ``dx_pixels`` of its own pixels east (optionally
    warped to ``crs`` first)."""
    from affine import Affine
    from rasterio.warp import calculate_default_transform

    from conftest import SAMPLE

    with rasterio.open(SAMPLE / "rmnp_rgb.tif") as src:
        prof, data = src.profile, src.read()
        if crs is not None:
            t, w, h = calculate_default_transform(src.crs, crs, src.width, src.height,
                                                  *src.bounds)
            warped = np.zeros((src.count, h, w), "uint8")
            reproject(data, warped, src_transform=src.transform, src_crs=src.crs,
                      dst_transform=t, dst_crs=crs, resampling=Resampling.nearest)
            prof.update(crs=crs, transform=t, width=w, height=h)
            data = warped
    t = prof["transform"]
    prof["transform"] = Affine(t.a, t.b, t.c + dx_pixels * t.a, t.d, t.e, t.f)
    path = tmp_path / name
    with rasterio.open(path, "w", **prof) as dst:
        dst.write(data)
    return str(path)


@pytest.fixture
def sample_shadow(tmp_path, runner):
    from conftest import SAMPLE

    out = tmp_path / "s.tif"
    res = runner.invoke(cli, ["shade", str(SAMPLE / "rmnp_dem.tif"), "-o", str(out), "-e", "20",
                              "--lambert", "-q"])
    assert res.exit_code == 0, res.output
    return str(out)


@pytest.mark.parametrize("crs", [None, "EPSG:32613"])
def test_composite_without_overlap_names_both_extents(tmp_path, runner, sample_shadow, crs):
    from rasterio.warp import transform_bounds

    far = _moved_imagery(tmp_path, "far.tif", 2000, crs)  # ~3 degrees east of the DEM
    for out in ("c.tif", "c.png"):
        res = runner.invoke(cli, ["composite", sample_shadow, far, "-o", str(tmp_path / out)])
        assert res.exit_code == 1, res.output
        errors = [x for x in res.output.splitlines() if x.startswith("Error")]
        assert len(errors) == 1 and "does not overlap" in errors[0], res.output
        with rasterio.open(sample_shadow) as s, rasterio.open(far) as i:
            geo = i.crs.is_geographic
            fmt = "{:.6f}" if geo else "{:.1f}"
            shadow_left = transform_bounds(s.crs, i.crs, *s.bounds, densify_pts=21)[0]
            assert fmt.format(shadow_left) in errors[0]  # the shadow's extent, imagery's CRS
            assert fmt.format(i.bounds.left) in errors[0]  # the imagery's extent
            assert f"EPSG:{i.crs.to_epsg()}" in errors[0]
    assert listdir_clean(tmp_path) == ["far.tif", "s.tif"]


def test_partial_overlap_still_composites(tmp_path, runner, sample_shadow):
    part = _moved_imagery(tmp_path, "part.tif", 320, "EPSG:32613")  # shares ~1/3 with the DEM
    out = tmp_path / "c.tif"
    res = runner.invoke(cli, ["composite", sample_shadow, part, "-o", str(out)])
    assert res.exit_code == 0, res.output
    with rasterio.open(out) as c, rasterio.open(part) as i:
        changed = (c.read() != i.read()).any(axis=0)
        warped = _warped(sample_shadow, part)
    assert changed.any()
    assert not changed[np.isnan(warped)].any()  # outside the shadow map: the imagery as it was


def test_overlap_under_a_pixel_is_refused(tmp_path, runner, sample_shadow):
    from affine import Affine

    from conftest import SAMPLE

    # the imagery starts 0.3 of its pixel before the DEM's east edge: the extents touch, but
    # no imagery pixel centre is on the shadow map
    with rasterio.open(SAMPLE / "rmnp_rgb.tif") as src, rasterio.open(sample_shadow) as s:
        prof, data = src.profile, src.read()
        t = prof["transform"]
        prof["transform"] = Affine(t.a, t.b, s.bounds.right - 0.3 * t.a, t.d, t.e, t.f)
    sliver = tmp_path / "sliver.tif"
    with rasterio.open(sliver, "w", **prof) as dst:
        dst.write(data)
    res = runner.invoke(cli, ["composite", sample_shadow, str(sliver), "-o",
                              str(tmp_path / "c.tif")])
    assert res.exit_code == 1 and "lands on the imagery" in res.output, res.output
    assert listdir_clean(tmp_path) == ["s.tif", "sliver.tif"]


def test_shade_and_animate_over_without_overlap_fail_before_shading(tmp_path, runner,
                                                                     monkeypatch):
    import demshade.animate
    import demshade.api

    from conftest import SAMPLE

    far = _moved_imagery(tmp_path, "far.tif", -2000)

    def never(*a, **k):
        raise AssertionError("shaded before checking the overlap")

    monkeypatch.setattr(demshade.api, "shade_file", never)
    monkeypatch.setattr(demshade.animate, "shade_file", never)
    dem = str(SAMPLE / "rmnp_dem.tif")
    res = runner.invoke(cli, ["shade", dem, "-o", str(tmp_path / "o.tif"), "--over", far])
    assert res.exit_code == 1 and "does not overlap" in res.output, res.output
    res = runner.invoke(cli, ["animate", dem, "-o", str(tmp_path / "frames"), "--frames", "2",
                              "--over", far, "--gif", str(tmp_path / "a.gif")])
    assert res.exit_code == 1 and "does not overlap" in res.output, res.output
    assert listdir_clean(tmp_path) == ["far.tif"]
