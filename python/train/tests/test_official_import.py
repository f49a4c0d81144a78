"""Import of released PlaneDepth checkpoints (official.py, export --official-weights).

The official files are written here from this project's own network with randomised weights and
BatchNorm statistics, in the official key names and layout (an independent spelling of the
mapping, inverted), with `height`/`width` in encoder.pth as the official `save_model` writes them.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import torch
from torch import nn

from planedepth_train import export
from planedepth_train.checkpoint import model_from_checkpoint
from planedepth_train.config import Config
from planedepth_train.models import build_model
from planedepth_train.official import OfficialImportError, import_official, official_model
from planedepth_train.rectify import full_grid

torch.set_num_threads(1)
H, W = 64, 160
ASPP_DILATIONS = (3, 6, 12, 18, 24)


def randomise(model: nn.Module, seed: int) -> nn.Module:
    """Random weights at varied scales, random BatchNorm affine and running statistics."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.weight.copy_(0.5 + torch.rand(m.weight.shape, generator=g))
                m.bias.copy_(0.2 * torch.randn(m.bias.shape, generator=g))
                m.running_mean.copy_(0.3 * torch.randn(m.running_mean.shape, generator=g))
                m.running_var.copy_(0.5 + torch.rand(m.running_var.shape, generator=g))
                m.num_batches_tracked.fill_(int(torch.randint(1, 1000, (1,), generator=g)))
            elif isinstance(m, nn.Conv2d):
                m.weight.mul_(0.5 + torch.rand(1, generator=g))
                if m.bias is not None:
                    m.bias.copy_(0.1 * torch.randn(m.bias.shape, generator=g))
    return model.eval()


def official_state(model: nn.Module, cfg: Config, fc: bool = True) -> tuple[dict, dict]:
    """(encoder.pth dict, depth.pth dict) in the official layout."""
    sd = model.state_dict()
    enc = {k[len("encoder.") :]: v.clone() for k, v in sd.items() if k.startswith("encoder.")}
    if fc:  # the official encoder keeps torchvision's classifier; the import drops it
        enc["encoder.fc.weight"] = torch.randn(1000, model.encoder.num_ch_enc[-1])
        enc["encoder.fc.bias"] = torch.randn(1000)
    enc["height"], enc["width"] = cfg.height, cfg.width
    # official DepthDecoder construction order -> (project prefix, official sub-key renaming)
    order: list[tuple[str, dict[str, str] | None]] = []
    if cfg.use_npe:
        order.append(("npe.net.", None))
    for k in range(5):
        order += [(f"decoder.upconv0.{k}.", None), (f"decoder.upconv1.{k}.", None)]
    if cfg.use_denseaspp:
        table = {
            "blocks.0.1.": "ASPP_3.conv1.",
            "blocks.0.2.": "ASPP_3.norm2.",
            "blocks.0.4.": "ASPP_3.conv2.",
            "project.1.": "classification.1.",
        }
        for b, d in enumerate(ASPP_DILATIONS[1:], start=1):
            for ours, theirs in ((0, "norm1"), (2, "conv1"), (3, "norm2"), (5, "conv2")):
                table[f"blocks.{b}.{ours}."] = f"ASPP_{d}.{theirs}."
        order.append(("decoder.aspp.", table))
    order += [("heads.dispconv.", None), ("heads.sigmaconv.", None)]
    if cfg.plane_residual:
        order.append(("heads.residualconv.", None))
    dec: dict[str, torch.Tensor] = {}
    for i, (prefix, table) in enumerate(order):
        for k, v in sd.items():
            if not k.startswith(prefix):
                continue
            rest = k[len(prefix) :]
            if table is not None:
                head = next(t for t in table if rest.startswith(t))
                rest = table[head] + rest[len(head) :]
            dec[f"decoder.{i}.{rest}"] = v.clone()
    assert len(enc) - 2 - 2 * fc + len(dec) == len(sd)  # every project tensor written once
    return enc, dec


def write_official(folder: Path, enc: dict, dec: dict, opt: dict | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(enc, folder / "encoder.pth")
    torch.save(dec, folder / "depth.pth")
    if opt is not None:
        (folder.parent / "opt.json").write_text(json.dumps(opt, indent=2))
    return folder


def small_cfg(*extra: str) -> Config:
    return Config.preset("paper").override(["encoder_layers=18", f"width={W}", f"height={H}", *extra])


@pytest.fixture(scope="module")
def small_official(tmp_path_factory: pytest.TempPathFactory) -> tuple[nn.Module, dict, dict]:
    """A ResNet-18 + NPE + DenseASPP + residual network and its official dicts."""
    torch.manual_seed(1)
    cfg = small_cfg()
    model = randomise(build_model(cfg), 1)
    enc, dec = official_state(model, cfg)
    return model, enc, dec


def test_paper_round_trip_is_exact(tmp_path: Path) -> None:
    torch.manual_seed(0)
    cfg = Config.preset("paper").override(["width=192", "height=96"])
    model = randomise(build_model(cfg), 0)
    enc, dec = official_state(model, cfg)
    assert len(dec) and sum(k.startswith("encoder.fc.") for k in enc) == 2
    folder = write_official(tmp_path / "run" / "last_models", enc, dec)
    got, imp = official_model(folder)
    assert imp.opt_json is None and imp.encoder_layers == 50
    assert (imp.cfg.width, imp.cfg.height, imp.cfg.n_planes, imp.cfg.num_ep) == (192, 96, 63, 8)
    assert imp.cfg.use_denseaspp and imp.cfg.plane_residual and imp.cfg.use_npe
    assert imp.cfg.h_min == pytest.approx(1.00008, abs=1e-12) and imp.cfg.h_max == pytest.approx(2.00016, abs=1e-12)
    want, have = model.state_dict(), got.state_dict()
    assert set(want) == set(have)
    assert all(torch.equal(want[k], have[k]) for k in want)
    image = torch.rand(1, 3, 96, 192, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        for a, b in zip(model(image, full_grid(1, 96, 192)), got(image, full_grid(1, 96, 192))):
            assert torch.equal(a, b)


def test_opt_json_sets_the_plane_set_and_export_records_the_source(small_official, tmp_path: Path) -> None:
    _, enc, dec = small_official
    plain = import_official(write_official(tmp_path / "a" / "w", enc, dec))
    assert plain.opt_json is None and (plain.cfg.n_vertical, plain.cfg.n_ground) == (49, 14)
    # a 40 + 8 plane model with another disparity range, described by its opt.json
    torch.manual_seed(2)
    cfg = small_cfg("n_vertical=40", "n_ground=8", "d_min=1.5", "d_max=250")
    model = randomise(build_model(cfg), 2)
    e2, d2 = official_state(model, cfg)
    opt = {
        "disp_levels": 40,
        "xz_levels": 8,
        "yz_levels": 0,
        "disp_min": 1.5,
        "disp_max": 250.0,
        "num_ep": 8,
        "pe_type": "neural",
        "render_probability": False,
        "use_denseaspp": True,
        "plane_residual": True,
        "use_mixture_loss": True,
        "net_type": "ResNet",
        "learning_rate": 1e-4,
    }
    folder = write_official(tmp_path / "b" / "last_models", e2, d2, opt)
    imp = import_official(folder)
    assert imp.opt_json == (tmp_path / "b" / "opt.json").resolve()
    assert (imp.cfg.n_vertical, imp.cfg.n_ground, imp.cfg.d_min, imp.cfg.d_max) == (40, 8, 1.5, 250.0)
    # without its opt.json the 48 planes do not match the official defaults
    (tmp_path / "b" / "opt.json").unlink()
    with pytest.raises(OfficialImportError, match=r"dispconv has 48 output planes.*49 \+ 14"):
        import_official(folder)
    (tmp_path / "b" / "opt.json").write_text(json.dumps(opt))
    out, ckpt = tmp_path / "m.onnx", tmp_path / "m.ckpt"
    rc = export.main(["--official-weights", str(folder), "--out", str(out), "--save-checkpoint", str(ckpt)])
    assert rc == 0
    import onnx

    props = {p.key: p.value for p in onnx.load(str(out), load_external_data=False).metadata_props}
    assert props["planedepth.source"] == "official"
    assert props["planedepth.official_folder"] == "b/last_models"
    assert props["planedepth.official_opt_json"] == "read"
    assert props["planedepth.config"] == "official-resnet18"
    assert (props["planedepth.n_vertical"], props["planedepth.n_ground"]) == ("40", "8")
    assert (props["planedepth.width"], props["planedepth.height"]) == (str(W), str(H))
    assert float(props["planedepth.h_min"]) == pytest.approx(1.00008, abs=1e-12)
    back, bcfg, _ = model_from_checkpoint(ckpt)  # usable as --init-from and as a stage-3 --teacher
    assert bcfg.to_dict() == imp.cfg.to_dict()
    assert all(torch.equal(v, back.state_dict()[k]) for k, v in model.state_dict().items())
    from planedepth_train.distill import load_teacher

    teacher = load_teacher(Config.from_dict({**imp.cfg.to_dict(), "stage": 3, "teacher": str(ckpt)}))
    assert not any(p.requires_grad for p in teacher.parameters())
    assert export.main(["--random-init", "tiny", "--out", str(out), "--save-checkpoint", str(ckpt)]) == 2


def _expect(folder: Path, pattern: str) -> None:
    with pytest.raises(OfficialImportError, match=pattern):
        official_model(folder)


def test_every_refusal_names_its_option(small_official, tmp_path: Path) -> None:
    _, enc, dec = small_official
    n = max(int(k.split(".")[1]) for k in dec)  # residualconv, the last module
    disp, sigma = n - 2, n - 1

    def case(name: str, e: dict | None = None, d: dict | None = None, opt: dict | None = None) -> Path:
        return write_official(tmp_path / name / "w", e if e is not None else enc, d if d is not None else dec, opt)

    no_sigma = {k: v for k, v in dec.items() if not k.startswith(f"decoder.{sigma}.")}
    no_sigma = {
        (f"decoder.{sigma}." + k.split(".", 2)[2] if k.startswith(f"decoder.{n}.") else k): v
        for k, v in no_sigma.items()
    }
    _expect(case("nosigma", d=no_sigma), r"use_mixture_loss=false .* not supported")
    _expect(case("yz", opt={"yz_levels": 4}), r"opt\.json: yz_levels=4 is not supported")
    _expect(case("render", opt={"render_probability": True}), r"render_probability is not supported")
    short = dict(dec)
    short[f"decoder.{disp}.conv.weight"] = dec[f"decoder.{disp}.conv.weight"][:-1]
    short[f"decoder.{disp}.conv.bias"] = dec[f"decoder.{disp}.conv.bias"][:-1]
    _expect(case("render_keys", d=short), r"render_probability \(dispconv has one plane less")
    _expect(case("freq", opt={"pe_type": "frequency"}), r"pe_type=frequency is not supported")
    shifted = {k: v for k, v in dec.items() if not k.startswith("decoder.0.")}  # Embedder: no weights
    _expect(case("freq_keys", d=shifted), r"pe_type=frequency \(decoder module 0 has no weights\)")
    _expect(case("plade_opt", opt={"net_type": "PladeNet"}), r"net_type=PladeNet is not supported")
    plade = tmp_path / "plade" / "w"
    plade.mkdir(parents=True)
    torch.save({"x": torch.zeros(1)}, plade / "plade.pth")
    _expect(plade, r"plade\.pth: PladeNet / FalNet is not supported")
    _expect(case("clash", opt={"use_denseaspp": False}), r"disagree with the weights: \['use_denseaspp=False")
    extra = {**dec, f"decoder.{n}.3.weight": torch.zeros(1)}
    _expect(case("unmapped", d=extra), rf"unmapped \['depth\.pth:decoder\.{n}\.3\.weight'\]")
    missing = {k: v for k, v in dec.items() if k != f"decoder.{disp}.conv.bias"}
    _expect(case("missing", d=missing), r"missing \['heads\.dispconv\.conv\.bias'\]")
    enc_missing = {k: v for k, v in enc.items() if k != "encoder.layer2.0.bn1.running_var"}
    _expect(case("enc_missing", e=enc_missing), r"missing \['encoder\.encoder\.layer2\.0\.bn1\.running_var'\]")
    no_size = {k: v for k, v in enc.items() if k != "height"}
    _expect(case("nosize", e=no_size), r"encoder\.pth: needs integer 'height' and 'width'")
    odd = {**enc, "module.conv1.weight": torch.zeros(1)}
    _expect(case("odd_enc", e=odd), r"not ResnetEncoder weights: \['module\.conv1\.weight'\]")
    _expect(tmp_path / "nowhere", r"not a directory")
    empty = tmp_path / "empty" / "w"
    empty.mkdir(parents=True)
    _expect(empty, r"encoder\.pth: not found")
    bad_json = case("badjson")
    (bad_json.parent / "opt.json").write_text("{not json")
    _expect(bad_json, r"opt\.json: not readable JSON")
    # the CLI turns a refusal into exit code 2 with the message
    assert export.main(["--official-weights", str(tmp_path / "yz" / "w"), "--out", str(tmp_path / "x.onnx")]) == 2
    assert not (tmp_path / "x.onnx").exists()


def test_a_network_without_npe_denseaspp_and_residual_shifts_the_indices(tmp_path: Path) -> None:
    torch.manual_seed(4)
    cfg = small_cfg("use_npe=false", "use_denseaspp=false", "plane_residual=false")
    model = randomise(build_model(cfg), 4)
    enc, dec = official_state(model, cfg)
    assert max(int(k.split(".")[1]) for k in dec) == 11  # 10 upconvs, dispconv, sigmaconv
    opt = {"num_ep": 0, "use_denseaspp": False, "plane_residual": False}
    got, imp = official_model(write_official(tmp_path / "r" / "w", enc, dec, opt))
    assert not (imp.cfg.use_npe or imp.cfg.use_denseaspp or imp.cfg.plane_residual)
    assert all(torch.equal(v, got.state_dict()[k]) for k, v in model.state_dict().items())
    shutil.rmtree(tmp_path / "r")


def test_colour_multipliers_are_drawn_per_image_as_the_official_pair_transforms() -> None:
    """RandomColorBrightness: a fresh U(0.8, 1.2) factor per channel AND image (left and right
    differ); gamma and brightness stay one draw per item."""
    from planedepth_train.data import color_augment

    x = torch.full((3, 2, 2), 0.5)
    left, right, both = [], [], 0
    for seed in range(400):
        do = torch.rand(3, generator=torch.Generator().manual_seed(seed)) < 0.5
        a, b = color_augment([x, x], torch.Generator().manual_seed(seed))
        ra, rb = a[:, 0, 0] / 0.5, b[:, 0, 0] / 0.5
        if do.tolist() == [False, False, True]:  # only the per-channel step fired
            assert float(ra.min()) >= 0.8 - 1e-6 and float(ra.max()) <= 1.2 + 1e-6
            left.append(ra)
            right.append(rb)
        elif do.tolist() == [True, True, False]:  # shared gamma and brightness: both images alike
            assert torch.equal(a, b)
            both += 1
    assert len(left) > 30 and both > 30
    la, rb_ = torch.stack(left).flatten(), torch.stack(right).flatten()
    assert not torch.allclose(la, rb_)
    corr = float(torch.corrcoef(torch.stack([la, rb_]))[0, 1])
    assert abs(corr) < 0.3  # independent draws (a shared draw gives 1.0)


def test_bad_sizes_and_opt_json_are_one_line_naming_file_and_key(small_official, tmp_path: Path, capsys) -> None:
    _, enc, dec = small_official

    def refused(name: str, pattern: str, e: dict | None = None, opt_text: bytes | None = None) -> None:
        folder = write_official(tmp_path / name / "w", e if e is not None else enc, dec)
        if opt_text is not None:
            (folder.parent / "opt.json").write_bytes(opt_text)
        assert export.main(["--official-weights", str(folder), "--out", str(tmp_path / "x.onnx")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
        assert re.search(pattern, err), err
        assert not (tmp_path / "x.onnx").exists()

    huge = {**enc, "height": 10**9, "width": 10**9}
    refused("huge", r"encoder\.pth: entries 'height' and 'width' \(1000000000x1000000000\) exceed .* 8192", e=huge)
    refused("deep", r"opt\.json: JSON nested too deeply", opt_text=b"[" * 100000 + b"]" * 100000)
    refused("latin1", r"opt\.json: not UTF-8 text", opt_text=b'{"net_type": "r\xe9seau"}')
    refused("type", r"opt\.json: key 'disp_min' must be a finite number, got 'two'", opt_text=b'{"disp_min": "two"}')
    refused("int", r"opt\.json: key 'disp_levels' must be an integer, got 4\.5", opt_text=b'{"disp_levels": 4.5}')
    refused("nan", r"opt\.json: key 'disp_max' must be a finite number, got nan", opt_text=b'{"disp_max": NaN}')
    refused(
        "order",
        r"opt\.json: keys 'disp_min' and 'disp_max' need 0 < disp_min < disp_max, got 300, 2",
        opt_text=b'{"disp_min": 300, "disp_max": 2}',
    )
    refused(
        "few",
        r"opt\.json: the imported options give an invalid config: need n_ground = 0 or >= 2",
        opt_text=b'{"disp_levels": 62, "xz_levels": 1}',
    )


def test_hr_official_import_passes_the_default_export_check(tmp_path: Path, capsys) -> None:
    """The largest supported network (the released HR model's shape: ResNet-50 + DenseASPP at
    1280x384) with seeded random weights and perturbed BatchNorm statistics exports with the
    default --tol; its measured noise stays below it (issue 29: 2.63e-05 > the old 1e-05)."""
    torch.manual_seed(29)
    cfg = Config.preset("paper").override(["width=1280", "height=384"])
    assert cfg.encoder_layers == 50 and cfg.use_denseaspp
    cfg.pretrained = ""
    model = build_model(cfg).eval()
    g = torch.Generator().manual_seed(29)
    with torch.no_grad():  # running variances 0.3-0.8: activations grow layer by layer, as trained ones
        for m in model.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.weight.copy_(0.5 + torch.rand(m.weight.shape, generator=g))
                m.bias.copy_(0.2 * torch.randn(m.bias.shape, generator=g))
                m.running_mean.copy_(0.3 * torch.randn(m.running_mean.shape, generator=g))
                m.running_var.copy_(0.3 + 0.5 * torch.rand(m.running_var.shape, generator=g))
            elif isinstance(m, nn.Conv2d):
                m.weight.mul_(0.5 + torch.rand(1, generator=g))
                if m.bias is not None:
                    m.bias.copy_(0.1 * torch.randn(m.bias.shape, generator=g))
    enc, dec = official_state(model, cfg)
    folder = write_official(tmp_path / "hr" / "w", enc, dec)
    del model, enc, dec
    out = tmp_path / "hr.onnx"
    assert export.main(["--official-weights", str(folder), "--out", str(out)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("verify:"))
    noise = max(float(m) for m in re.findall(r"(?:logits|sigma|residual) ([0-9.e+-]+) \(scale", line))
    print(f"HR fp32 noise {noise:.3g} (default --tol {export.DEFAULT_TOL:g})")
    assert 1e-5 < noise < export.DEFAULT_TOL  # measured 1.9e-5: the old default 1e-5 refused it
    assert export.DEFAULT_TOL >= 3 * export.FP32_NOISE
