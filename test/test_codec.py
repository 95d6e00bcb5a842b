"""Tests of vspeed_ros.ros.codec: Image, CompressedImage, PointCloud2 tables, CameraInfo."""

import array

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage, Image, PointCloud2, PointField
from std_msgs.msg import Header

from vspeed_ros.core.formats.tables import BLOB_DTYPE, VEHICLE_DTYPE
from vspeed_ros.ros.codec import camera_info_from_calibration, cloud_to_table, \
    compressed_to_numpy, ENCODINGS, image_to_numpy, ImageDecodeError, numpy_to_compressed, \
    numpy_to_image, table_to_cloud, to_bgr

RNG = np.random.default_rng(7)


def _random_image(encoding: str, height: int = 5, width: int = 7) -> np.ndarray:
    dtype, channels = ENCODINGS[encoding]
    shape = (height, width) if channels == 1 else (height, width, channels)
    if dtype.kind == 'f':
        return RNG.normal(size=shape).astype(dtype)
    return RNG.integers(0, np.iinfo(dtype).max, size=shape, dtype=dtype)


def _padded_message(arr: np.ndarray, encoding: str, pad: int, big: bool) -> Image:
    """Build an Image by hand: rows padded with ``pad`` junk bytes, chosen endianness."""
    dtype, _ = ENCODINGS[encoding]
    wire = arr.astype(dtype.newbyteorder('>' if big else '<'))
    rows = wire.reshape(arr.shape[0], -1).view(np.uint8)
    junk = np.full((arr.shape[0], pad), 0xAB, dtype=np.uint8)
    msg = Image(height=arr.shape[0], width=arr.shape[1], encoding=encoding,
                is_bigendian=int(big), step=rows.shape[1] + pad)
    msg.data = np.hstack([rows, junk]).tobytes()
    return msg


@pytest.mark.parametrize('encoding', sorted(ENCODINGS))
def test_image_round_trip_every_encoding(encoding):
    arr = _random_image(encoding)
    header = Header(frame_id='cam')
    header.stamp.sec, header.stamp.nanosec = 3, 500
    msg = numpy_to_image(arr, encoding, header)
    assert msg.step == arr.shape[1] * arr.dtype.itemsize * (arr.shape[2] if arr.ndim == 3 else 1)
    assert msg.header.frame_id == 'cam' and msg.header.stamp.nanosec == 500
    back = image_to_numpy(msg)
    assert back.dtype == arr.dtype and back.shape == arr.shape
    np.testing.assert_array_equal(back, arr)


@pytest.mark.parametrize('encoding', sorted(ENCODINGS))
@pytest.mark.parametrize('pad,big', [(1, False), (3, True), (5, False)])
def test_image_decode_honours_odd_step_and_endianness(encoding, pad, big):
    arr = _random_image(encoding, height=4, width=3)
    back = image_to_numpy(_padded_message(arr, encoding, pad, big))
    np.testing.assert_array_equal(back, arr)
    assert back.dtype.isnative


@pytest.mark.parametrize('encoding', sorted(ENCODINGS))
def test_encoded_data_is_what_the_message_setter_makes(encoding):
    # numpy_to_image stores its one copy of the pixels directly: the message must be
    # the one that assigning the bytes through the generated setter gives.
    arr = _random_image(encoding, height=6, width=9)
    msg = numpy_to_image(arr, encoding)
    by_setter = Image(height=msg.height, width=msg.width, encoding=msg.encoding,
                      is_bigendian=msg.is_bigendian, step=msg.step,
                      data=arr.astype(arr.dtype.newbyteorder('<')).tobytes())
    assert isinstance(msg.data, array.array) and msg.data.typecode == 'B'
    assert msg == by_setter
    assert serialize_message(msg) == serialize_message(by_setter)


@pytest.mark.parametrize('encoding', sorted(ENCODINGS))
def test_image_decode_without_copy_is_a_view_of_the_message_where_it_can_be(encoding):
    arr = _random_image(encoding, height=6, width=9)
    msg = numpy_to_image(arr, encoding)
    view = image_to_numpy(msg, copy=False)
    np.testing.assert_array_equal(view, image_to_numpy(msg))
    assert view.dtype.isnative and view.flags.c_contiguous
    # The same bytes as the message: no copy (the default copies).
    data = np.frombuffer(msg.data, np.uint8)
    assert np.shares_memory(view, data) and not np.shares_memory(image_to_numpy(msg), data)
    # Padded rows or big-endian data are copied to the array's layout as before.
    for pad, big in ((3, False), (0, True)):
        padded = _padded_message(arr, encoding, pad, big)
        back = image_to_numpy(padded, copy=False)
        np.testing.assert_array_equal(back, arr)
        assert back.dtype.isnative and back.flags.c_contiguous
        if big and arr.dtype.itemsize > 1:
            assert not np.shares_memory(back, np.frombuffer(padded.data, np.uint8))


def test_rgb8_returned_as_given_and_to_bgr_swaps():
    arr = np.zeros((2, 2, 3), np.uint8)
    arr[..., 0] = 10  # R
    arr[..., 2] = 30  # B
    back = image_to_numpy(numpy_to_image(arr, 'rgb8'))
    assert back[0, 0].tolist() == [10, 0, 30]
    assert to_bgr(back, 'rgb8')[0, 0].tolist() == [30, 0, 10]
    assert to_bgr(np.full((1, 1), 7, np.uint8), 'mono8')[0, 0].tolist() == [7, 7, 7]
    assert to_bgr(np.full((1, 1), 0x1234, np.uint16), 'mono16')[0, 0].tolist() == [0x12] * 3
    with pytest.raises(ValueError, match='32FC1'):
        to_bgr(np.zeros((1, 1), np.float32), '32FC1')


def _msg(**fields) -> Image:
    msg = Image(height=2, width=3, encoding='mono8', step=3)
    msg.data = bytes(6)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@pytest.mark.parametrize('fields,match', [
    ({'encoding': 'yuv422'}, 'unsupported image encoding'),
    ({'height': 0, 'step': 3}, 'zero size'),
    ({'width': 0}, 'zero size'),
    ({'step': 2}, 'step 2 is shorter'),
    ({'data': bytes(5)}, 'data has 5 bytes'),
    ({'data': bytes(7)}, 'data has 7 bytes'),
])
def test_image_decode_refuses_bad_messages(fields, match):
    with pytest.raises(ImageDecodeError, match=match):
        image_to_numpy(_msg(**fields))


def test_max_pixels_checked_before_size_or_allocation():
    # A huge claimed size with no data: refused for its size, nothing allocated.
    msg = _msg(height=100_000, width=100_000, step=100_000, data=b'')
    with pytest.raises(ImageDecodeError, match='max_pixels'):
        image_to_numpy(msg, max_pixels=1_000_000)
    assert image_to_numpy(_msg(), max_pixels=6).shape == (2, 3)
    with pytest.raises(ImageDecodeError, match='max_pixels=5'):
        image_to_numpy(_msg(), max_pixels=5)


def test_numpy_to_image_refuses_mismatched_arrays():
    with pytest.raises(ValueError, match='bgr8'):
        numpy_to_image(np.zeros((2, 2), np.uint8), 'bgr8')
    with pytest.raises(ValueError, match='mono16'):
        numpy_to_image(np.zeros((2, 2), np.uint8), 'mono16')
    with pytest.raises(ValueError, match='unsupported'):
        numpy_to_image(np.zeros((2, 2), np.uint8), 'bayer_rggb8')


def test_compressed_png_round_trip_is_exact():
    arr = _random_image('bgr8', 6, 9)
    msg = numpy_to_compressed(arr, fmt='png')
    assert isinstance(msg, CompressedImage) and msg.format == 'png'
    np.testing.assert_array_equal(compressed_to_numpy(msg), arr)
    broken = CompressedImage(format='jpeg')
    broken.data = b'not an image'
    with pytest.raises(ImageDecodeError, match='cannot decode'):
        compressed_to_numpy(broken)
    with pytest.raises(ImageDecodeError, match='max_pixels'):
        compressed_to_numpy(msg, max_pixels=10)


@pytest.mark.parametrize('dtype', [BLOB_DTYPE, VEHICLE_DTYPE])
def test_table_cloud_round_trip(dtype):
    table = np.zeros(4, dtype=dtype)
    for i, name in enumerate(dtype.names):
        table[name] = np.arange(4) * (i + 1)
    header = Header(frame_id='road')
    cloud = table_to_cloud(table, header)
    assert isinstance(cloud, PointCloud2)
    assert cloud.height == 1 and cloud.width == 4 and cloud.is_dense
    assert [f.name for f in cloud.fields] == list(dtype.names)
    assert [f.offset for f in cloud.fields] == [dtype.fields[n][1] for n in dtype.names]
    assert cloud.point_step == dtype.itemsize and cloud.row_step == 4 * dtype.itemsize
    assert cloud.header.frame_id == 'road'
    back = cloud_to_table(cloud, dtype)
    assert back.dtype == dtype
    np.testing.assert_array_equal(back, table)
    empty = cloud_to_table(table_to_cloud(table[:0], header), dtype)
    assert empty.shape == (0,)


def test_cloud_field_types_follow_pointfield_constants():
    cloud = table_to_cloud(np.zeros(1, VEHICLE_DTYPE), Header())
    types = {f.name: f.datatype for f in cloud.fields}
    assert types['x'] == PointField.FLOAT32
    assert types['id'] == PointField.UINT32
    assert types['measured'] == PointField.UINT8


def test_cloud_to_table_reads_big_endian_and_padded_layouts():
    dtype = np.dtype([('a', np.float32), ('b', np.uint16)])
    wire = np.dtype({'names': ['a', 'b'], 'formats': ['>f4', '>u2'], 'offsets': [0, 8],
                     'itemsize': 12})
    rows = np.zeros(3, wire)
    rows['a'] = [1.5, -2.0, 3.25]
    rows['b'] = [1, 2, 65535]
    cloud = PointCloud2(height=1, width=3, is_bigendian=True, point_step=12, row_step=36,
                        fields=[PointField(name='a', offset=0, datatype=7, count=1),
                                PointField(name='b', offset=8, datatype=4, count=1)])
    cloud.data = rows.tobytes()
    back = cloud_to_table(cloud, dtype)
    assert back['a'].tolist() == [1.5, -2.0, 3.25]
    assert back['b'].tolist() == [1, 2, 65535]


def test_cloud_to_table_refuses_other_layouts():
    cloud = table_to_cloud(np.zeros(2, BLOB_DTYPE), Header())
    with pytest.raises(ValueError, match='do not match'):
        cloud_to_table(cloud, VEHICLE_DTYPE)
    cloud.data = cloud.data[:-1]
    with pytest.raises(ValueError, match='bytes'):
        cloud_to_table(cloud, BLOB_DTYPE)
    with pytest.raises(ValueError, match='1-D'):
        table_to_cloud(np.zeros((2, 2), BLOB_DTYPE), Header())


def test_camera_info_from_calibration_mapping():
    cal = {'image_width': 640, 'image_height': 480, 'distortion_model': 'plumb_bob',
           'camera_matrix': {'rows': 3, 'cols': 3, 'data': [500, 0, 320, 0, 510, 240, 0, 0, 1]},
           'distortion_coefficients': {'rows': 1, 'cols': 5, 'data': [0.1, -0.2, 0, 0, 0.01]}}
    header = Header(frame_id='cam')
    info = camera_info_from_calibration(cal, header)
    assert (info.width, info.height) == (640, 480)
    assert list(info.k) == [500, 0, 320, 0, 510, 240, 0, 0, 1]
    assert list(info.d) == [0.1, -0.2, 0, 0, 0.01]
    assert list(info.r) == [1, 0, 0, 0, 1, 0, 0, 0, 1]
    assert list(info.p) == [500, 0, 320, 0, 0, 510, 240, 0, 0, 0, 1, 0]
    assert info.distortion_model == 'plumb_bob' and info.header.frame_id == 'cam'


def test_camera_info_from_calibration_file_and_errors(tmp_path):
    path = tmp_path / 'cal.yaml'
    path.write_text('image_width: 4\nimage_height: 3\n'
                    'camera_matrix: {rows: 3, cols: 3, data: [2, 0, 1, 0, 2, 1, 0, 0, 1]}\n')
    assert list(camera_info_from_calibration(path, Header()).k)[0] == 2
    with pytest.raises(ValueError, match='camera_matrix'):
        camera_info_from_calibration({'image_width': 4, 'image_height': 3}, Header())
    with pytest.raises(ValueError, match='image_width'):
        camera_info_from_calibration({'camera_matrix': [1] * 9}, Header())
    with pytest.raises(ValueError, match='cannot read calibration file'):
        camera_info_from_calibration(tmp_path / 'missing.yaml', Header())
