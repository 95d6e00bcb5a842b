"""
Property tests (hypothesis) over calibration files, Image headers and PointCloud2 tables.

* ``load_calibration`` of any file (YAML built from calibration keys with
  random values, or random bytes) raises nothing but ``ValueError`` or
  ``OSError``.
* ``image_to_numpy`` of any header (sizes, step, encoding, endianness, data
  length) raises nothing but ``ImageDecodeError`` and never allocates more
  than a few times the data it was given, whatever size is declared.
* ``cloud_to_table`` of any PointCloud2 layout raises nothing but
  ``ValueError``.
"""

from pathlib import Path
import tempfile
import tracemalloc
from types import SimpleNamespace

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np

from vspeed_ros.core.camera.calibration import load_calibration
from vspeed_ros.core.formats.tables import BLOB_DTYPE
from vspeed_ros.ros.codec import cloud_fields, cloud_to_table, ENCODINGS, image_to_numpy, \
    ImageDecodeError
import yaml

UINT32 = st.integers(min_value=0, max_value=2 ** 32 - 1)
SMALL = st.integers(min_value=0, max_value=64)
ANY_SCALAR = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 6, 10 ** 6),
                       st.floats(allow_nan=True, allow_infinity=True),
                       st.text(max_size=8))
NUMBERS = st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                             st.integers(-1000, 1000)), max_size=13)
MATRIX = st.one_of(ANY_SCALAR, NUMBERS, st.fixed_dictionaries(
    {'rows': st.integers(-1, 4), 'cols': st.integers(-1, 6), 'data': NUMBERS}))
POINT = st.fixed_dictionaries({'pixel': st.one_of(NUMBERS, ANY_SCALAR),
                               'world': st.one_of(NUMBERS, ANY_SCALAR)})
CALIBRATION = st.dictionaries(
    st.sampled_from(['image_width', 'image_height', 'camera_name', 'camera_matrix',
                     'distortion_model', 'distortion_coefficients', 'extrinsics',
                     'ground_points', 'reference_distance', 'projection_matrix']),
    st.one_of(ANY_SCALAR, MATRIX,
              st.fixed_dictionaries({'rotation': MATRIX, 'translation': NUMBERS}),
              st.lists(POINT, max_size=6),
              st.fixed_dictionaries({'pixels': st.lists(NUMBERS, max_size=3),
                                     'meters': ANY_SCALAR})))
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _load(text: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / 'cal.yaml'
        path.write_bytes(text)
        try:
            load_calibration(path)
        except (ValueError, OSError):
            pass


@SETTINGS
@given(CALIBRATION)
def test_load_calibration_raises_only_value_or_os_error(document):
    _load(yaml.safe_dump(document).encode())


@SETTINGS
@given(st.binary(max_size=300))
def test_load_calibration_of_random_bytes(data):
    _load(data)


@SETTINGS
@given(height=UINT32, width=UINT32, step=UINT32, big=st.booleans(),
       encoding=st.one_of(st.sampled_from(sorted(ENCODINGS)), st.text(max_size=6)),
       n_data=st.integers(0, 4096), exact=st.booleans())
def test_image_header_decode_is_bounded(height, width, step, big, encoding, n_data, exact):
    if exact and step * height <= 4096:
        n_data = step * height  # consistent headers too, not only lies
    msg = SimpleNamespace(height=height, width=width, step=step, is_bigendian=int(big),
                          encoding=encoding, data=bytes(n_data))
    tracemalloc.start()
    try:
        image_to_numpy(msg, max_pixels=1_000_000)
    except ImageDecodeError:
        pass
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    # Decoding copies the pixels at most twice; the declared size never matters.
    assert peak <= 3 * n_data + 64 * 1024


@SETTINGS
@given(height=SMALL, width=st.one_of(SMALL, UINT32), point_step=st.one_of(SMALL, UINT32),
       row_step=st.one_of(SMALL, UINT32), big=st.booleans(), n_data=st.integers(0, 512),
       drop_field=st.booleans(), datatype=st.integers(0, 10))
def test_cloud_layout_decode_raises_only_value_error(height, width, point_step, row_step,
                                                     big, n_data, drop_field, datatype):
    fields = [SimpleNamespace(name=n, offset=o, datatype=c, count=k)
              for n, o, c, k in cloud_fields(BLOB_DTYPE)]
    if drop_field:
        fields = fields[1:]
    fields[-1].datatype = datatype
    msg = SimpleNamespace(height=height, width=width, fields=fields, is_bigendian=big,
                          point_step=point_step, row_step=row_step, data=bytes(n_data))
    try:
        table = cloud_to_table(msg, BLOB_DTYPE)
    except ValueError:
        return
    assert table.dtype == BLOB_DTYPE and len(table) == height * width
    assert np.asarray(table).nbytes <= n_data * BLOB_DTYPE.itemsize + BLOB_DTYPE.itemsize
