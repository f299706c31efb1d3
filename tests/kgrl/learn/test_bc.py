import numpy as np
import pytest
import torch

from kgrl.errors import ConfigError, RunFolderError
from kgrl.learn.bc import (
    BCConfig,
    load_network,
    make_network,
    predict,
    save_network,
    train_bc,
)
from kgrl.learn.bc_config import MLPNet
from kgrl.learn.reader import PolicyReader


@pytest.fixture(scope="module")
def field(task):
    """A smooth rotational policy: the cloned net must reproduce it."""
    rng = np.random.default_rng(0)
    pts = rng.uniform([0, 0], [600, 500], (400, 2))
    c = pts - [300, 250]
    a = 4.0 * np.stack([-c[:, 1], c[:, 0]], 1) / np.linalg.norm(c, axis=1, keepdims=True)
    return pts, a, PolicyReader(pts, task.config)


@pytest.mark.parametrize("style", ["mlp", "fourier", "rbf"])
@pytest.mark.slow
def test_clone_fits_a_smooth_field(task, field, style):
    pts, a, reader = field
    net, stats = train_bc(
        pts, a, reader, BCConfig(style=style, epochs=300, mlp=MLPNet(epochs=300), augment=1), task.config
    )
    assert stats["mean_angle_error_deg"] < 20 and stats["params"] > 0
    out = predict(net, pts, task.config)
    assert out.shape == pts.shape and np.abs(out).max() <= 4.0


def test_output_is_bounded_and_smooth(task):
    net = make_network(BCConfig(style="fourier"), task.config)
    x = np.stack([np.linspace(0, 600, 1001), np.full(1001, 250.0)], 1)
    y = predict(net, x, task.config)
    assert np.abs(y).max() <= task.config.max_step
    assert np.abs(np.diff(y, axis=0)).max() < 0.5  # no jumps between 0.6-unit neighbours


def test_a_pen_draws_the_same_path_alone_and_among_others(task, field):
    """A network's action at a point does not depend on the batch it is asked in, so the
    pen-down point chosen over a batch of candidates draws the same path alone (on the arm).
    In float32 rows differed by ~1e-6 between batch sizes and drawings diverged."""
    from kgrl.learn.bc import as_policy
    from kgrl.task.core import rollout

    torch.manual_seed(0)
    net = make_network(BCConfig(style="fourier"), task.config)
    rng = np.random.default_rng(1)
    x = rng.uniform([0, 0], [600, 500], (301, 2))
    alone = np.vstack([predict(net, x[i : i + 1], task.config) for i in range(0, 301, 30)])
    np.testing.assert_allclose(alone, predict(net, x, task.config)[::30], rtol=0, atol=1e-12)
    policy = as_policy(net, task.config, 4.0)
    one = rollout(task, x[:1], policy, 150)["paths"][0]
    many = rollout(task, x, policy, 150)["paths"][0]
    np.testing.assert_allclose(one, many, rtol=0, atol=1e-6)
    with torch.no_grad():  # new weights: the float64 twin follows them
        for p in net.parameters():
            p.mul_(0.5)
    with torch.no_grad():
        want = net(torch.as_tensor(x[:5], dtype=torch.float32)).numpy() * task.config.max_step
    np.testing.assert_allclose(predict(net, x[:5], task.config), want, atol=1e-5)


def test_a_large_batch_runs_on_the_cores_and_gives_the_same_numbers(task, monkeypatch):
    """predict: a batch of PARALLEL_ROWS rows or more runs on cores() torch threads, a smaller
    one on one thread, the caller's count restored after; the numbers are the same to the bit
    for every count (a drawing must not depend on the machine's cores)."""
    from kgrl.learn import bc, threads

    net = make_network(BCConfig(style="fourier"), task.config, phase=True)
    x = np.random.default_rng(2).uniform([0, 0, 0], [600, 500, 1], (bc.PARALLEL_ROWS + 90, 3))
    counts, real = [], torch.set_num_threads
    monkeypatch.setattr(torch, "set_num_threads", lambda n: (counts.append(n), real(n)))
    monkeypatch.setattr(bc, "free_cores", threads.cores)  # as on an idle machine (the load: free_cores' own test)
    real(1)
    outs = {}
    for cores in ("1", "2"):
        monkeypatch.setenv("KGRL_CORES", cores)
        outs[cores] = predict(net, x, task.config)
    assert counts == [2, 1] and torch.get_num_threads() == 1  # 1 core: never set
    assert np.array_equal(outs["1"], outs["2"])
    real(2)
    counts.clear()
    small = predict(net, x[:10], task.config)
    assert counts == [1, 2] and torch.get_num_threads() == 2
    np.testing.assert_allclose(small, outs["1"][:10], rtol=0, atol=1e-12)  # rows, not bits


def test_the_fit_layout_of_the_phase_features_gives_the_same_head_to_the_bit(task):
    """PhaseFourierPolicy.for_fit splits the features into contiguous (features, hat) once
    for the fit; the head on the split and on the whole features agree to the bit, values
    and gradients (a wrong slice or a swapped pair turns this red)."""
    net = make_network(BCConfig(style="fourier"), task.config, phase=True)
    x = torch.as_tensor(np.random.default_rng(3).uniform([0, 0, 0], [600, 500, 1], (500, 3)), dtype=torch.float32)
    with torch.no_grad():
        F = net.features(x)
    outs = []
    for f in (F, net.for_fit(F)):
        y = net.head(f)
        outs.append((y, torch.autograd.grad((y**2).sum(), list(net.parameters()))))
    assert torch.equal(outs[0][0], outs[1][0])
    assert all(torch.equal(a, b) for a, b in zip(outs[0][1], outs[1][1]))
    plain = make_network(BCConfig(style="fourier"), task.config)
    assert plain.for_fit(F) is F  # the other styles fit on the features as they are


def test_save_load_round_trip(tmp_path, task, field):
    pts, a, reader = field
    cfg = BCConfig(style="mlp", epochs=5, mlp=MLPNet(hidden=16, epochs=5))
    net, _ = train_bc(pts, a, reader, cfg, task.config)
    save_network(net, cfg, tmp_path / "bc.pt")
    net2, cfg2 = load_network(tmp_path / "bc.pt", task.config)
    assert cfg2 == cfg
    np.testing.assert_array_equal(predict(net, pts, task.config), predict(net2, pts, task.config))
    torch.save({"junk": torch.zeros(3)}, tmp_path / "bad.pt")
    (tmp_path / "bad.pt.json").write_text((tmp_path / "bc.pt.json").read_text())
    with pytest.raises(RunFolderError, match="do not fit"):
        load_network(tmp_path / "bad.pt", task.config)
    with pytest.raises(RunFolderError, match="missing"):
        load_network(tmp_path / "none.pt", task.config)


def test_the_fit_runs_the_steps_its_config_gives(task, field, monkeypatch):
    """L-BFGS fits the mlp style for ``mlp.epochs``, the others (and every Adam fit) for
    ``epochs``; a refit's ``iterations`` replaces either."""
    from kgrl.learn import bc

    pts, a, reader = field
    seen = []
    real = bc._fit_lbfgs
    monkeypatch.setattr(bc, "_fit_lbfgs", lambda params, obj, n, tuner: seen.append(n) or real(params, obj, n, tuner))
    for style, opt, iters, want in [
        ("mlp", "lbfgs", None, 4),
        ("fourier", "lbfgs", None, 3),
        ("mlp", "adam", None, 3),
        ("mlp", "lbfgs", 2, 2),
        ("fourier", "adam", 5, 5),
    ]:
        cfg = BCConfig(style=style, optimizer=opt, epochs=3, mlp=MLPNet(epochs=4), augment=0)
        _, stats = train_bc(pts, a, reader, cfg, task.config, iterations=iters)
        assert stats["iterations"] == want
        if iters is None:
            assert bc.fit_iterations(cfg) == want
    assert seen == [4, 3, 2]  # the L-BFGS fits, with the count they were given


def test_bad_style():
    with pytest.raises(ConfigError, match="style must be one of"):
        BCConfig(style="transformer")


@pytest.mark.parametrize("optimizer", ["lbfgs", "adam"])
def test_optimizers_reduce_the_loss_and_fit_features_once(task, field, optimizer):
    """Both optimisers fit (the loss falls well below the untrained network's), and training on
    precomputed features equals the network's own forward pass."""
    import torch

    from kgrl.learn.bc import training_data

    pts, a, reader = field
    cfg = BCConfig(style="fourier", optimizer=optimizer, epochs=150, augment=1)
    x, y = training_data(pts, a, reader, cfg, task.config)
    X, Y = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    with torch.no_grad():
        untrained = float(((make_network(cfg, task.config)(X) - Y) ** 2).sum(-1).mean())
    net, stats = train_bc(pts, a, reader, cfg, task.config)
    assert stats["final_loss"] < 0.3 * untrained
    with torch.no_grad():
        full = float(((net(X) - Y) ** 2).sum(-1).mean())
    assert full == pytest.approx(stats["final_loss"], rel=1e-4)  # float32 summation order


def _phase_only_net(n_anchor: int = 5):
    """A phase network whose read-outs ignore the position: anchor m's read-out is its bias
    alone, a direction of angle m · 30°, so what it outputs says which phase it read."""
    import torch

    from kgrl.learn.networks import PhaseFourierPolicy

    net = PhaseFourierPolicy(600.0, 500.0, hidden=8, n_freq=2, n_phase=2, n_anchor=n_anchor)
    ang = np.radians(30.0 * np.arange(n_anchor))
    with torch.no_grad():
        net.out.weight.zero_()
        net.out.bias.copy_(torch.tensor(0.5 * np.stack([np.cos(ang), np.sin(ang)], 1).ravel(), dtype=torch.float32))
    return net, ang


def test_the_phase_networks_read_out_follows_the_phase_it_is_given():
    """At anchor k's phase the read-out is anchor k's; halfway between two anchors, their mean.
    Red if the read-out is fed phase 0 (or any constant phase)."""
    import torch

    net, ang = _phase_only_net()
    want = 0.5 * np.stack([np.cos(ang), np.sin(ang)], 1)
    phis = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 0.125])
    x = torch.tensor([[300.0, 250.0, p] for p in phis], dtype=torch.float32)
    with torch.no_grad():
        out = np.arctanh(net(x).numpy())
    np.testing.assert_allclose(out[:5], want, atol=1e-5)
    np.testing.assert_allclose(out[5], (want[0] + want[1]) / 2, atol=1e-5)


def test_a_phase_policy_acts_on_the_phase_its_tracker_gives():
    """PhaseNetPolicy.act: each pen's action is the network's at the phase the knowledge's
    tracker gives it there (its direction names the anchor). Red if act feeds the network a
    constant phase."""
    from kgrl.knowledge.extract import extract_knowledge
    from kgrl.knowledge.phase import phase_feature
    from kgrl.learn.bc import PhaseNetPolicy
    from kgrl.learn.rl_config import PhaseConfig
    from kgrl.learn.states import phase_map
    from kgrl.task import Task, TaskConfig
    from kgrl.task.demos import DemoConfig, generate_demos
    from kgrl.task.shapes import standard

    tc = TaskConfig()
    task = Task(tc, standard("s_curve", tc))
    know = extract_knowledge(generate_demos(task.standard, DemoConfig(profile="online", n_demos=4), tc))
    pm = phase_map(know, tc, PhaseConfig())
    net, ang = _phase_only_net(n_anchor=24)
    policy = PhaseNetPolicy(net, pm, tc, length=4.0)
    mean = know.stages.mean_traj
    pos = mean[np.linspace(5, len(mean) - 5, 6).astype(int)]  # along the stroke: early to late stages
    start = np.zeros(len(pos), dtype=np.int64)
    a, phase, _ = policy.act(start, pos, None, np.zeros(len(pos)))
    assert len(set(phase.tolist())) >= 3  # the tracker puts them in different stages
    phi = phase_feature(phase, pm.n_stages) * 23  # the anchor each reads, fractional
    k0 = np.floor(phi).astype(int)
    frac = phi - k0
    c = 0.5 * np.stack([np.cos(ang), np.sin(ang)], 1)
    want = np.tanh((1 - frac)[:, None] * c[k0] + frac[:, None] * c[np.minimum(k0 + 1, 23)])  # the net's tanh
    want = 4.0 * want / np.linalg.norm(want, axis=1, keepdims=True)  # read as a direction, 4 units long
    np.testing.assert_allclose(a, want, atol=1e-4)
