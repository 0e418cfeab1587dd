"""warpvol.io (load / save) and warpvol.assets: formats, geometry, round trips and error messages."""

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import warpvol as wv
from warpvol import assets, io

# Bundled assets against shared/data/MANIFEST.md: dims (x, y, z) there -> shape (z, y, x) here.
EXPECTED = {
    "ct_head_headsq.nrrd": dict(shape=(93, 64, 64), dtype=np.int16, spacing=(3.2, 3.2, 1.5),
                                origin=(0, 0, 0), range=(0, 3926)),
    "mri_head_small_vtk.nrrd": dict(shape=(42, 62, 48), dtype=np.uint8, spacing=(4, 4, 4), origin=(0, 0, 0)),
    "mra_carotid.vti": dict(shape=(45, 49, 76), dtype=np.float32, spacing=(1, 1, 1), origin=(100, 80, 1),
                            range=(0, 580)),
    "sim_neghip_64x64x64_uint8.nhdr": dict(shape=(64, 64, 64), dtype=np.uint8, spacing=(1, 1, 1),
                                           origin=(0, 0, 0)),
    "micro_arabidopsis_embryo.tif": dict(shape=(106, 112, 109), dtype=np.uint8, spacing=(1, 1, 1),
                                         origin=(0, 0, 0)),
}

# An anisotropic spacing and an off-origin grid whose decimal values are not exact binary fractions.
SPACING = (0.1, 1.0 / 3.0, 2.9)
ORIGIN = (-12.5, 1.0 / 7.0, 100.1)


def _asymmetric(shape=(3, 4, 5), dtype=np.float64, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.random(shape) * 1000).astype(dtype)


# --- bundled assets ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_asset_loads_with_manifest_geometry(name):
    exp = EXPECTED[name]
    vol = wv.load(assets.path(name))
    assert vol.shape == exp["shape"]
    assert vol.data.dtype == exp["dtype"]
    # spacing / origin are parsed from decimal text in the headers: exact to float64 rounding (rtol 1e-12)
    np.testing.assert_allclose(vol.spacing, exp["spacing"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(vol.origin, exp["origin"], rtol=1e-12, atol=0)
    if "range" in exp:
        assert vol.scalar_range == pytest.approx(exp["range"], abs=0)  # integer-valued: exact
    assert vol.name == name.rsplit(".", 1)[0]


def test_asset_module_names_path_and_default():
    names = assets.names()
    assert set(EXPECTED) <= set(names)
    assert not any(n.endswith((".raw", ".md", ".json")) for n in names)
    assert assets.DEFAULT == "ct_head_headsq.nrrd"
    assert assets.path("ct_head_headsq") == assets.path("ct_head_headsq.nrrd")  # stem or file name
    assert assets.path().name == assets.DEFAULT
    vol = assets.load_asset()
    assert vol.shape == EXPECTED[assets.DEFAULT]["shape"]
    with pytest.raises(ValueError, match=r"unknown asset 'nope'.*ct_head_headsq\.nrrd"):
        assets.path("nope")


def test_default_volume_is_package_data_and_examples_are_in_the_checkout():
    """The default volume ships inside the package (with its licence), the examples stay in assets/."""
    pkg = assets.package_directory()
    assert assets.path() == pkg / assets.DEFAULT and pkg.parent == Path(wv.__file__).resolve().parent
    assert (pkg / "LICENSE").is_file() and "Ken Martin" in (pkg / "README.md").read_text()
    assert assets.directories() == [assets.directory(), pkg]
    assert not (assets.directory() / assets.DEFAULT).exists()  # one copy only
    assert assets.path("mra_carotid").parent == assets.directory()


def test_asset_dir_follows_env_var(tmp_path, monkeypatch):
    shutil.copy(assets.path("mri_head_small_vtk.nrrd"), tmp_path / "tiny.nrrd")
    monkeypatch.setenv("WARPVOL_ASSETS", str(tmp_path))
    assert assets.directory() == tmp_path
    # the package's volumes are always there (the default CT head and the benchmark's neghip)
    assert assets.names() == [assets.DEFAULT, "sim_neghip_64x64x64_uint8.nhdr", "tiny.nrrd"]
    assert assets.load_asset("tiny").shape == (42, 62, 48)
    shutil.copy(assets.path(), tmp_path / assets.DEFAULT)
    assert assets.path() == tmp_path / assets.DEFAULT  # the example directory comes first


def test_unknown_asset_names_every_directory_searched(tmp_path, monkeypatch):
    missing = tmp_path / "nowhere"
    monkeypatch.setenv("WARPVOL_ASSETS", str(missing))
    with pytest.raises(ValueError) as info:
        assets.path("mra_carotid")
    msg = str(info.value)
    assert f"{missing} ($WARPVOL_ASSETS, does not exist)" in msg
    assert f"{assets.package_directory()} (package data)" in msg
    assert msg.endswith(f"available: {assets.DEFAULT}, sim_neghip_64x64x64_uint8.nhdr")


def test_carotid_scalars_and_vectors():
    path = assets.path("mra_carotid.vti")
    a = wv.load(path)
    b = wv.load(path, scalars="scalars")
    assert np.array_equal(a.data, b.data)
    with pytest.raises(ValueError, match=r"mra_carotid\.vti.*'vectors' has 3 components"):
        wv.load(path, scalars="vectors")
    with pytest.raises(ValueError, match=r"mra_carotid\.vti.*no point array named 'pressure'"):
        wv.load(path, scalars="pressure")


def test_keyword_overrides_header_and_name():
    vol = wv.load(assets.path("ct_head_headsq.nrrd"), spacing=SPACING, origin=ORIGIN, name="head")
    assert np.array_equal(vol.spacing, SPACING)  # passed straight through: exact
    assert np.array_equal(vol.origin, ORIGIN)
    assert vol.name == "head"


def test_neghip_matches_raw_bytes():
    # the .nhdr says raw little-endian uchar 64^3 with x fastest: a C-order reshape gives (z, y, x)
    vol = wv.load(assets.path("sim_neghip_64x64x64_uint8.nhdr"))
    raw = np.fromfile(assets.path("sim_neghip_64x64x64_uint8.nhdr").with_suffix(".raw"), np.uint8)
    assert np.array_equal(vol.data, raw.reshape(64, 64, 64))  # exact


# --- round trips -------------------------------------------------------------------------------

@pytest.mark.parametrize("ext", [".npy", ".nrrd", ".vti"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int16, np.uint16, np.uint8])
def test_save_load_round_trip_is_exact(tmp_path, ext, dtype):
    vol = wv.Volume(_asymmetric(dtype=dtype), spacing=SPACING, origin=ORIGIN, name="rt")
    path = io.save(vol, tmp_path / f"vol{ext}")
    back = wv.load(path)
    assert back.data.dtype == vol.data.dtype
    assert np.array_equal(back.data, vol.data)  # lossless: exact
    assert np.array_equal(back.spacing, vol.spacing)  # 17 significant digits / binary: exact
    assert np.array_equal(back.origin, vol.origin)


def test_save_bool_and_nan(tmp_path):
    mask = wv.Volume(_asymmetric() > 500, spacing=SPACING, origin=ORIGIN)
    for ext in (".npy", ".vti", ".nrrd"):
        back = wv.load(io.save(mask, tmp_path / f"m{ext}"))
        assert np.array_equal(back.data.astype(bool), mask.data)  # values exact (NRRD stores uint8 0/1)
    arr = _asymmetric()
    arr[1, 2, 3] = np.nan
    vol = wv.Volume(arr)
    for ext in (".npy", ".vti", ".nrrd"):
        back = wv.load(io.save(vol, tmp_path / f"n{ext}"))
        assert np.array_equal(back.data, vol.data, equal_nan=True)  # NaN survives: exact


def test_npy_without_sidecar_defaults(tmp_path):
    arr = _asymmetric()
    np.save(tmp_path / "plain.npy", arr)
    vol = wv.load(tmp_path / "plain.npy")
    assert np.array_equal(vol.data, arr)
    assert np.array_equal(vol.spacing, (1, 1, 1)) and np.array_equal(vol.origin, (0, 0, 0))
    vol = wv.load(tmp_path / "plain.npy", spacing=(2, 3, 4), origin=(1, 2, 3))
    assert np.array_equal(vol.spacing, (2, 3, 4)) and np.array_equal(vol.origin, (1, 2, 3))


def test_pyvista_round_trip_and_point_positions():
    vol = wv.Volume(_asymmetric((3, 4, 5)), spacing=SPACING, origin=ORIGIN)
    grid = vol.to_pyvista()
    assert grid.dimensions == (5, 4, 3)  # (nx, ny, nz)
    back = wv.Volume.from_pyvista(grid)
    assert np.array_equal(back.data, vol.data)
    assert np.array_equal(back.spacing, vol.spacing) and np.array_equal(back.origin, vol.origin)
    pts = np.asarray(grid.points)
    vals = np.asarray(grid.point_data["scalars"])
    nz, ny, nx = vol.shape
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                n = i + nx * (j + ny * k)  # VTK point id: x fastest
                assert vals[n] == vol.data[k, j, i]  # same sample: exact
                # pyvista computes origin + index * spacing itself: equal to float64 rounding (1e-12)
                np.testing.assert_allclose(pts[n], vol.index_to_world((i, j, k)), rtol=0, atol=1e-12)
                np.testing.assert_allclose(pts[n], np.add(ORIGIN, np.multiply((i, j, k), SPACING)),
                                           rtol=0, atol=1e-12)


# --- NIfTI and TIFF ----------------------------------------------------------------------------

def test_nifti_transposes_xyz_to_zyx(tmp_path):
    nib = pytest.importorskip("nibabel")
    arr_xyz = _asymmetric((5, 4, 3), dtype=np.float32)  # NIfTI order (x, y, z)
    affine = np.diag([0.5, 0.25, 2.0, 1.0])
    affine[:3, 3] = (10.0, -20.0, 30.5)
    path = tmp_path / "t.nii.gz"
    nib.save(nib.Nifti1Image(arr_xyz, affine), str(path))
    vol = wv.load(path)
    assert vol.shape == (3, 4, 5)
    for i in range(5):
        for j in range(4):
            for k in range(3):
                assert vol.data[k, j, i] == arr_xyz[i, j, k]  # exact
    # zooms and the translation are stored as float32 in the header: compare at float32 rounding
    np.testing.assert_allclose(vol.spacing, (0.5, 0.25, 2.0), rtol=1e-7)
    np.testing.assert_allclose(vol.origin, (10.0, -20.0, 30.5), rtol=1e-7)
    assert vol.name == "t"

    # (x, y, z, 1) drops the trailing axis; a real 4-D image is refused with its shape
    nib.save(nib.Nifti1Image(arr_xyz[..., None], affine), str(tmp_path / "t1.nii"))
    assert wv.load(tmp_path / "t1.nii").shape == (3, 4, 5)
    nib.save(nib.Nifti1Image(np.stack([arr_xyz, arr_xyz], -1), affine), str(tmp_path / "t4.nii"))
    with pytest.raises(ValueError, match=r"t4\.nii.*\(5, 4, 3, 2\)"):
        wv.load(tmp_path / "t4.nii")


def test_nifti_rotated_affine_uses_zooms_and_translation(tmp_path):
    nib = pytest.importorskip("nibabel")
    arr_xyz = _asymmetric((5, 4, 3), dtype=np.float32)
    c, s = np.cos(0.3), np.sin(0.3)
    affine = np.array([[2 * c, -3 * s, 0, 1.0], [2 * s, 3 * c, 0, 2.0], [0, 0, -1.5, 3.0], [0, 0, 0, 1]])
    nib.save(nib.Nifti1Image(arr_xyz, affine), str(tmp_path / "rot.nii"))
    vol = wv.load(tmp_path / "rot.nii")
    np.testing.assert_allclose(vol.spacing, (2.0, 3.0, 1.5), rtol=1e-6)  # float32 header zooms
    np.testing.assert_allclose(vol.origin, (1.0, 2.0, 3.0), rtol=1e-6)
    assert vol.data[2, 1, 0] == arr_xyz[0, 1, 2]  # index order kept: exact


def test_tiff_stack_with_imagej_spacing(tmp_path):
    tifffile = pytest.importorskip("tifffile")
    arr = _asymmetric((4, 5, 6), dtype=np.uint16)  # (z, y, x)
    path = tmp_path / "stack.tif"
    tifffile.imwrite(path, arr, imagej=True, resolution=(1 / 0.5, 1 / 0.25),
                     metadata={"spacing": 2.0, "unit": "um", "axes": "ZYX"})
    vol = wv.load(path)
    assert vol.shape == (4, 5, 6) and vol.data.dtype == np.uint16
    assert np.array_equal(vol.data, arr)  # exact
    # resolutions are stored as rationals of 2 and 4 px/unit: 0.5 and 0.25 come back exactly (1e-12)
    np.testing.assert_allclose(vol.spacing, (0.5, 0.25, 2.0), rtol=1e-12)
    assert np.array_equal(vol.origin, (0, 0, 0))


def test_tiff_plain_stack_defaults(tmp_path):
    tifffile = pytest.importorskip("tifffile")
    arr = _asymmetric((3, 4, 5), dtype=np.float32)
    tifffile.imwrite(tmp_path / "plain.tiff", arr, photometric="minisblack")
    vol = wv.load(tmp_path / "plain.tiff")
    assert np.array_equal(vol.data, arr)
    assert np.array_equal(vol.spacing, (1, 1, 1))  # no resolution metadata: default exact
    tifffile.imwrite(tmp_path / "flat.tif", arr[0], photometric="minisblack")
    with pytest.raises(ValueError, match=r"flat\.tif.*2-D image of shape \(4, 5\)"):
        wv.load(tmp_path / "flat.tif")
    tifffile.imwrite(tmp_path / "rgb.tif", arr, photometric="rgb", planarconfig="separate")
    with pytest.raises(ValueError, match=r"rgb\.tif.*3 samples per pixel"):
        wv.load(tmp_path / "rgb.tif")


# --- errors ------------------------------------------------------------------------------------

def _copy_neghip(tmp_path):
    hdr = assets.path("sim_neghip_64x64x64_uint8.nhdr")
    shutil.copy(hdr, tmp_path / hdr.name)
    return tmp_path / hdr.name, hdr.with_suffix(".raw")


def test_missing_file(tmp_path):
    path = tmp_path / "absent.nrrd"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        wv.load(path)


def test_unknown_extension(tmp_path):
    path = tmp_path / "volume.xyz"
    path.write_bytes(b"\0" * 16)
    with pytest.raises(ValueError, match=r"volume\.xyz.*'\.xyz'.*supported: .*\.nrrd.*\.vti"):
        wv.load(path)
    with pytest.raises(ValueError, match=r"volume\.png.*supported: \.npy, \.nrrd, \.vti"):
        io.save(wv.Volume(np.zeros((2, 2, 2))), tmp_path / "volume.png")


def test_truncated_raw_behind_nhdr(tmp_path):
    hdr, raw = _copy_neghip(tmp_path)
    (tmp_path / raw.name).write_bytes(raw.read_bytes()[:100_000])
    with pytest.raises(ValueError, match=rf"{re.escape(hdr.name)}.*100000 bytes, expected 262144"):
        wv.load(hdr)


def test_missing_raw_behind_nhdr(tmp_path):
    hdr, raw = _copy_neghip(tmp_path)
    with pytest.raises(FileNotFoundError, match=rf"{re.escape(hdr.name)}.*{re.escape(raw.name)}"):
        wv.load(hdr)


def test_cut_nrrd_header(tmp_path):
    src = assets.path("ct_head_headsq.nrrd").read_bytes()
    cut = tmp_path / "cut.nrrd"
    cut.write_bytes(src[:60])  # inside the comment lines: no field survives
    with pytest.raises(ValueError, match=r"cut\.nrrd.*missing field\(s\) type, dimension, sizes, encoding"):
        wv.load(cut)
    partial = tmp_path / "partial.nrrd"
    partial.write_bytes(src[:2000])  # whole header, a fraction of the gzip data
    with pytest.raises(ValueError, match=r"partial\.nrrd.*expected 64x64x93 samples of type 'int16'"):
        wv.load(partial)


def test_non_axis_aligned_nrrd(tmp_path):
    nrrd = pytest.importorskip("nrrd")
    c, s = np.cos(0.2), np.sin(0.2)
    header = {"space dimension": 3, "space directions": np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])}
    nrrd.write(str(tmp_path / "rot.nrrd"), np.zeros((2, 3, 4), np.uint8), header, index_order="C")
    with pytest.raises(ValueError, match=r"rot\.nrrd.*not axis-aligned"):
        wv.load(tmp_path / "rot.nrrd")


def test_garbage_vti(tmp_path):
    path = tmp_path / "garbage.vti"
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 1000, dtype=np.uint8).tobytes())
    with pytest.raises(ValueError, match=r"garbage\.vti.*corrupt or truncated VTK file"):
        wv.load(path)
    cut = tmp_path / "cut.vti"
    cut.write_bytes(assets.path("mra_carotid.vti").read_bytes()[:100_000])
    with pytest.raises(ValueError, match=r"cut\.vti.*corrupt or truncated VTK file"):
        wv.load(cut)


def test_wrong_dimensionality(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((4, 5)))
    with pytest.raises(ValueError, match=r"flat\.npy.*3-D.*\(4, 5\)"):
        wv.load(tmp_path / "flat.npy")
    np.save(tmp_path / "vec.npy", np.zeros((2, 3, 4, 3)))
    with pytest.raises(ValueError, match=r"vec\.npy.*\(2, 3, 4, 3\).*multi-component"):
        wv.load(tmp_path / "vec.npy")
    np.save(tmp_path / "thin.npy", np.zeros((1, 3, 4)))
    with pytest.raises(ValueError, match=r"thin\.npy.*at least 2 samples.*\(1, 3, 4\)"):
        wv.load(tmp_path / "thin.npy")


def test_scalars_only_for_vtk_formats(tmp_path):
    with pytest.raises(ValueError, match=r"ct_head_headsq\.nrrd.*scalars='x' only applies to VTK"):
        wv.load(assets.path("ct_head_headsq.nrrd"), scalars="x")


def test_vector_only_vti_needs_scalar_array(tmp_path):
    pv = pytest.importorskip("pyvista")
    grid = pv.ImageData(dimensions=(3, 4, 5))
    grid.point_data["v"] = np.zeros((grid.n_points, 3), np.float32)
    grid.save(str(tmp_path / "vec.vti"))
    with pytest.raises(ValueError, match=r"vec\.vti.*'v' has 3 components"):
        wv.load(tmp_path / "vec.vti")


def test_corrupt_npy_and_sidecar(tmp_path):
    (tmp_path / "bad.npy").write_bytes(b"definitely not numpy")
    with pytest.raises(ValueError, match=r"bad\.npy.*not a readable \.npy"):
        wv.load(tmp_path / "bad.npy")
    np.save(tmp_path / "ok.npy", np.zeros((2, 2, 2)))
    (tmp_path / "ok.npy.json").write_text("{oops")
    with pytest.raises(ValueError, match=r"ok\.npy\.json.*not a warpvol sidecar"):
        wv.load(tmp_path / "ok.npy")


@pytest.mark.parametrize("ext", [".mha", ".mhd", ".vtk"])
def test_metaimage_and_legacy_vtk(tmp_path, ext):
    vtk = pytest.importorskip("vtk")
    vol = wv.Volume(_asymmetric(dtype=np.int16), spacing=(0.5, 0.25, 2.0), origin=(1.0, -2.0, 3.5))
    grid = vol.to_pyvista()
    path = tmp_path / f"img{ext}"
    if ext == ".vtk":
        grid.save(str(path))  # legacy structured points
    else:
        writer = vtk.vtkMetaImageWriter()
        writer.SetFileName(str(path))
        writer.SetInputData(grid)
        writer.SetCompression(False)
        writer.Write()
    back = wv.load(path)
    assert back.data.dtype == np.int16 and np.array_equal(back.data, vol.data)  # exact
    # dyadic spacing / origin: exact in every text or binary header
    assert np.array_equal(back.spacing, vol.spacing) and np.array_equal(back.origin, vol.origin)
    if ext == ".mhd":
        (tmp_path / "img.raw").unlink()
        with pytest.raises(FileNotFoundError, match=r"img\.mhd.*img\.raw"):
            wv.load(path)


def test_vector_nrrd_is_refused_with_its_shape(tmp_path):
    nrrd = pytest.importorskip("nrrd")
    header = {"kinds": ["vector", "domain", "domain", "domain"], "space dimension": 3,
              "space directions": np.array([[np.nan] * 3, [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])}
    nrrd.write(str(tmp_path / "vec.nrrd"), np.zeros((3, 2, 3, 4), np.float32), header)  # x fastest: F order
    with pytest.raises(ValueError, match=r"vec\.nrrd.*\(4, 3, 2, 3\).*multi-component"):
        wv.load(tmp_path / "vec.nrrd")


def test_lazy_submodules_are_attributes_of_the_package():
    """``wv.<name>`` after a bare ``import warpvol as wv`` for every documented submodule
    (``wv.assets.load_asset`` is what assets/README.md shows)."""
    import importlib

    new = {"scenes": "analysis.scenes", "metrics": "analysis.metrics", "auto": "analysis.auto",
           "bench": "studies.bench", "stability": "studies.stability"}  # their modules since issue 14
    for name in ("assets", "io", "reference", "scenes", "metrics", "bench", "stability", "auto"):
        assert getattr(wv, name) is importlib.import_module(f"warpvol.{new.get(name, name)}")
    assert wv.assets.load_asset(wv.assets.DEFAULT).shape == wv.load(assets.path(assets.DEFAULT)).shape
