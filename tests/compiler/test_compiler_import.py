"""Importer: checkpoints -> IR, and the bad inputs it must name."""

import numpy as np
import pytest
import torch
from compiler_fixtures import TINY_RECIPE, compile_graph, make_tiny_model, random_density

from snn_deploy.compiler.importer import import_checkpoint, import_model
from snn_deploy.compiler.reference import float_forward
from snn_deploy.errors import UserError
from snn_deploy.recipe import load_recipe


def test_imported_graph_matches_model_forward():
    torch.set_num_threads(1)
    model = make_tiny_model()
    g = compile_graph(model, "imported")
    assert g.stage == "imported" and len(g.layers) == 5 and g.taps == (3, 4)
    assert g.input.shape == (1, 16, 12) and g.input.num_steps == 6
    assert [layer.stride for layer in g.layers] == [(2, 2), (1, 1), (2, 2), (1, 1), (2, 2)]
    x = random_density((2, 6, 1, 16, 12))
    with torch.no_grad():
        want = model.backbone(x, return_all=True)[1]
    got = float_forward(g, x.double()).spikes
    for a, b in zip(got, want, strict=True):
        assert a.shape == b.shape
        # float64 reference vs the float32 model: only threshold ties may differ
        assert float((a.float() != b).float().mean()) < 1e-3
    assert all(float(s.mean()) > 0.01 for s in want), "the fixture must spike in every block"


def test_import_checkpoint_records_provenance(tiny_checkpoint):
    imp = import_checkpoint(str(tiny_checkpoint))
    assert imp.name == "tiny.pt" and len(imp.sha256) == 64
    assert imp.graph.source == {"name": "tiny.pt", "sha256": imp.sha256}


def test_wrong_architecture_is_named(tmp_path):
    from snn_deploy.models.checkpoint import build_model, save_checkpoint

    recipe = {**TINY_RECIPE, "model": {**TINY_RECIPE["model"], "architecture": "dense-reference"}}
    path = save_checkpoint(tmp_path / "dense.pt", build_model(load_recipe(recipe)), recipe)
    with pytest.raises(UserError, match="dense-reference"):
        import_checkpoint(str(path))


def test_unknown_layer_is_named():
    model = make_tiny_model()
    model.backbone.blocks[2].dropout = torch.nn.Dropout(0.1)
    with pytest.raises(UserError, match=r"backbone\.blocks\.2: unknown layer.*dropout \(Dropout\)"):
        import_model(model, load_recipe(TINY_RECIPE))


def test_replaced_layer_is_named():
    model = make_tiny_model()
    model.backbone.blocks[1].bn = torch.nn.LayerNorm(8)
    with pytest.raises(UserError, match=r"blocks\.1\.bn: unknown layer LayerNorm"):
        import_model(model, load_recipe(TINY_RECIPE))


def test_missing_batchnorm_statistics_are_named():
    model = make_tiny_model()
    bn = model.backbone.blocks[3].bn
    bn.running_mean, bn.running_var = None, None
    with pytest.raises(UserError, match=r"blocks\.3\.bn: missing BatchNorm statistics"):
        import_model(model, load_recipe(TINY_RECIPE))


def test_missing_statistics_in_the_file_are_named(tmp_path):
    from snn_deploy.models.checkpoint import save_checkpoint

    path = save_checkpoint(tmp_path / "c.pt", make_tiny_model(), TINY_RECIPE)
    raw = torch.load(path, weights_only=True)
    del raw["state_dict"]["backbone.blocks.0.bn.running_var"]
    torch.save(raw, path)
    with pytest.raises(UserError, match=r"backbone\.blocks\.0\.bn\.running_var"):
        import_checkpoint(str(path))


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_weights_are_named(value):
    model = make_tiny_model()
    with torch.no_grad():
        model.backbone.blocks[1].conv.weight[0, 0, 0, 0] = value
    with pytest.raises(UserError, match=r"backbone\.blocks\.1\.conv\.weight has 1 NaN"):
        import_model(model, load_recipe(TINY_RECIPE))


def test_non_finite_weights_in_a_file_are_named(tmp_path):
    from snn_deploy.models.checkpoint import save_checkpoint

    path = save_checkpoint(tmp_path / "c.pt", make_tiny_model(), TINY_RECIPE)
    raw = torch.load(path, weights_only=True)
    raw["state_dict"]["backbone.blocks.4.bn.weight"][2] = float("nan")
    torch.save(raw, path)
    with pytest.raises(UserError, match=r"backbone\.blocks\.4\.bn\.weight"):
        import_checkpoint(str(path))


def test_ir_rejects_inconsistent_layers():
    g = compile_graph(stage="fused")
    bad = g.layers[1].replace  # shapes are checked on construction
    with pytest.raises(ValueError, match="does not connect"):
        bad(weight=np.zeros((8, 3, 3, 3)))
    with pytest.raises(ValueError, match="stage fused needs a PLIFNeuron"):
        g.replace(layers=compile_graph(stage="mapped").layers)
    with pytest.raises(ValueError, match="needs BN fused"):
        g.replace(layers=compile_graph(stage="imported").layers)
