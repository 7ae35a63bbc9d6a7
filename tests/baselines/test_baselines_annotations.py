import json

import numpy as np
import pytest

from snn_deploy.baselines.annotations import (
    Annotation,
    annotations_to_kitti,
    format_annotations,
    kitti_to_annotations,
    read_annotation_file,
    write_annotation_file,
)
from snn_deploy.data.calib import Calib
from snn_deploy.data.labels import Object3D
from snn_deploy.errors import UserError

TABLE_1 = """[{"psr": {"position": {"x": 1.867, "y": 2.035, "z": -1.915},
  "scale": {"x": 0.557, "y": 0.809, "z": 1.786}, "rotation": {"x": 0, "y": 0, "z": 1.113}},
  "obj_type": "Person", "obj_id": "1"}]"""


def test_reads_the_papers_table_1_example(tmp_path):
    path = tmp_path / "000000.json"
    path.write_text(TABLE_1)
    (ann,) = read_annotation_file(path)
    assert ann.obj_type == "Person" and ann.obj_id == "1"
    assert ann.to_lidar_box().tolist() == [1.867, 2.035, -1.915, 0.557, 0.809, 1.786, 1.113]


def test_write_read_round_trip_is_exact_and_deterministic(tmp_path):
    anns = [
        Annotation((1.0, -2.5, -1.0), (0.6, 0.5, 1.75), (0.0, 0.0, 0.3), "Person", "7"),
        Annotation((10.125, 3.0, -0.9), (4.2, 1.8, 1.5), (0.0, 0.0, -3.0), "Car", "8"),
    ]
    path = tmp_path / "a.json"
    write_annotation_file(path, anns)
    assert read_annotation_file(path) == anns
    assert path.read_text() == format_annotations(anns)
    assert list(json.loads(path.read_text())[0]) == ["psr", "obj_type", "obj_id"]


def test_kitti_conversion_both_ways_keeps_the_box():
    calib = Calib.kitti_default()
    boxes = np.array(
        [[8.0, 1.5, -0.8, 0.7, 0.6, 1.8, 0.4], [20.0, -4.0, -0.9, 4.0, 1.7, 1.5, -2.0]]
    )
    objects = [
        Object3D.from_lidar_box(b, calib, cls_name=c)
        for b, c in zip(boxes, ["Pedestrian", "Car"], strict=True)
    ]
    objects.append(Object3D.dont_care(np.array([0, 0, 10, 10])))
    anns = kitti_to_annotations(objects, calib)
    back = annotations_to_kitti(anns, calib)
    assert [a.obj_type for a in anns] == ["Person", "Car"] and [a.obj_id for a in anns] == [
        "1",
        "2",
    ]
    # Position and size survive exactly; the yaw to 1e-3 rad, because KITTI's camera is not
    # exactly level and a camera-frame rotation_y drops the heading's vertical component.
    for got in ([a.to_lidar_box() for a in anns], [o.to_lidar_box(calib) for o in back]):
        np.testing.assert_allclose(np.array(got)[:, :6], boxes[:, :6], atol=1e-9)
        np.testing.assert_allclose(np.array(got)[:, 6], boxes[:, 6], atol=1e-3)
    assert [o.cls for o in back] == ["Pedestrian", "Car"]


@pytest.mark.parametrize(
    "text, message",
    [
        ("{not json", "not valid JSON"),
        ('{"psr": {}}', "JSON list"),
        ('[{"obj_type": "Person", "obj_id": "1"}]', "object 0: needs a 'psr'"),
        (TABLE_1.replace('"z": 1.786', '"z": "tall"'), "psr.scale.z must be a finite number"),
        (TABLE_1.replace('"z": 1.786', '"z": -1.0'), "scale must be positive"),
        (TABLE_1.replace('"obj_type": "Person", ', ""), "obj_type"),
    ],
)
def test_bad_annotation_files_name_the_file(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(UserError, match=message) as exc:
        read_annotation_file(path)
    assert str(path) in str(exc.value)


def test_roll_or_pitch_cannot_become_kitti():
    ann = Annotation((1.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.2, 0.0, 0.0), "Person", "3")
    with pytest.raises(UserError, match=r"f.json: object 0 \(obj_id 3\) has roll/pitch"):
        annotations_to_kitti([ann], Calib.kitti_default(), where="f.json")


def test_convert_labels_command_round_trip(tmp_path):
    from snn_deploy.cli.main import main
    from snn_deploy.data.calib import write_calib
    from snn_deploy.data.kitti import write_velodyne
    from snn_deploy.data.labels import parse_label_file, write_label_file

    calib = Calib.kitti_default()
    root = tmp_path / "kitti"
    box = np.array([6.0, -1.0, -0.8, 0.6, 0.6, 1.75, 0.5])
    write_velodyne(root / "training" / "velodyne" / "000007.bin", np.zeros((1, 4), np.float32))
    write_calib(root / "training" / "calib" / "000007.txt", calib)
    obj = Object3D.from_lidar_box(box, calib, cls_name="Pedestrian")
    write_label_file(root / "training" / "label_2" / "000007.txt", [obj])
    main(["baseline", "convert-labels", str(root), str(tmp_path / "ann"), "--to", "paper"])
    (ann,) = read_annotation_file(tmp_path / "ann" / "000007.json")
    assert ann.obj_type == "Person"
    back = tmp_path / "back"
    write_calib(back / "training" / "calib" / "000007.txt", calib)
    main(["baseline", "convert-labels", str(tmp_path / "ann"), str(back), "--to", "kitti"])
    (again,) = parse_label_file(back / "training" / "label_2" / "000007.txt")
    # The 3-D fields agree at KITTI's printed precision; the 2-D box (recomputed from the box read
    # back at 0.01 m precision) to a pixel.
    a, b = again.to_kitti_line().split(), obj.to_kitti_line().split()
    assert a[:4] + a[8:] == b[:4] + b[8:]
    np.testing.assert_allclose(again.bbox2d, obj.bbox2d, atol=1.0)
    # Without the calibration the boxes cannot be placed in the camera frame.
    with pytest.raises(SystemExit):
        main(
            [
                "baseline",
                "convert-labels",
                str(tmp_path / "ann"),
                str(tmp_path / "x"),
                "--to",
                "kitti",
            ]
        )
