"""The relational referent resolver: block order from keypoints, and that it can learn
property references ("the rightmost block", "the other warm block") from examples."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dreamplan.training.dreamcell import DreamCell, DreamCellConfig, Referents, relations  # noqa: E402


def test_relations_order_blocks_left_to_right_and_near_to_far():
    uv = torch.tensor([[[-0.5, 0.0], [0.5, 0.1], [0.0, -0.3], [0.9, 0.2]]])  # x: red < yellow < green < blue
    dist = torch.tensor([[0.40, 0.30, 0.50, 0.45]])
    right, far = relations(uv, dist)
    assert right.shape == far.shape == (1, 4, 4)
    assert torch.allclose(torch.diagonal(right[0]), torch.full((4,), 0.5))
    # blue (3) is right of every other block, red (0) of none
    assert (right[0, 3, :3] > 0.99).all() and (right[0, 0, 1:] < 0.01).all()
    # green (1) is the nearest: nothing is nearer than it
    assert (far[0, 1, [0, 2, 3]] < 0.01).all()
    # the order is antisymmetric
    assert torch.allclose(right[0] + right[0].T, torch.ones(4, 4), atol=1e-6)


# --- a synthetic grounding task ------------------------------------------------------
#: reference kinds a command can use for a block; "colour" names it
KINDS = ("colour", "leftmost", "rightmost", "nearest", "farthest", "other_warm")
WARM = (0, 2)  # red, yellow in COLOURS order
N_ROLE = len(KINDS) + 4


def _referent(kind: str, x: np.ndarray, d: np.ndarray, exclude: int | None, colour: int) -> int | None:
    cand = [c for c in range(4) if c != exclude]
    if kind == "colour":
        return colour
    if kind == "other_warm":
        if exclude not in WARM:
            return None
        return WARM[1] if exclude == WARM[0] else WARM[0]
    key = {"leftmost": -x, "rightmost": x, "nearest": -d, "farthest": d}[kind]
    best = max(cand, key=lambda c: key[c])
    if sorted(key[c] for c in cand)[-2] > key[best] - 0.1:  # not clear enough for a person
        return None
    return best


def _batch(rng: np.random.Generator, n: int):
    """Scenes (uv, dist), role vectors (B, 2, N_ROLE): for pick and for place the kind
    of reference and the colour as one-hots (what the word attention would pool), and
    the (pick, place) they mean."""
    uv, dist, lang, roles = [], [], [], []
    while len(roles) < n:
        x = rng.uniform(-1, 1, 4)
        d = rng.uniform(0.3, 0.6, 4)
        pk, qk = rng.integers(len(KINDS) - 1), rng.integers(len(KINDS))  # pick is never "the other ..."
        pc, qc = rng.integers(4), rng.integers(4)
        pick = _referent(KINDS[pk], x, d * 4, None, pc)
        place = None if pick is None else _referent(KINDS[qk], x, d * 4, pick, qc)
        if place is None or place == pick:
            continue
        v = np.zeros((2, N_ROLE), np.float32)
        v[0, [pk, len(KINDS) + pc]] = 1
        v[1, [qk, len(KINDS) + qc]] = 1
        uv.append(np.stack([x, np.zeros(4)], 1))
        dist.append(d)
        lang.append(v)
        roles.append((pick, place))
    t = lambda a: torch.tensor(np.array(a), dtype=torch.float32)  # noqa: E731
    return t(uv), t(dist), t(lang), torch.tensor(roles)


def test_resolver_learns_property_references():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    ref = Referents(DreamCellConfig(vocab_size=10, lang_hidden=N_ROLE), width=64)
    opt = torch.optim.Adam(ref.parameters(), lr=3e-3)
    for _ in range(800):
        uv, dist, lang, roles = _batch(rng, 128)
        logits = ref(uv, dist, lang, torch.zeros(len(lang), N_ROLE))
        loss = torch.nn.functional.cross_entropy(logits.reshape(-1, 4), roles.reshape(-1))
        opt.zero_grad()
        loss.backward()
        opt.step()
    uv, dist, lang, roles = _batch(np.random.default_rng(1), 1000)
    with torch.no_grad():
        pred = ref(uv, dist, lang, torch.zeros(len(lang), N_ROLE)).argmax(-1)
    both = (pred == roles).all(-1).float().mean().item()
    assert both > 0.98, f"resolver got {both:.1%} of (pick, place) right"


def test_role_attention_ignores_padding():
    ref = Referents(DreamCellConfig(vocab_size=10))
    states = torch.randn(2, 6, 128)
    mask = torch.tensor([[1, 1, 1, 0, 0, 0], [1, 1, 1, 1, 1, 0]], dtype=torch.float32)
    q = ref.attend(states, mask)
    assert q.shape == (2, 2, 128)
    noisy = states.clone()
    noisy[0, 3:] = 100.0
    noisy[1, 5] = -100.0
    assert torch.allclose(ref.attend(noisy, mask), q)


def test_plan_reads_referents_from_the_first_scene():
    m = DreamCell(DreamCellConfig(vocab_size=30)).eval()
    obs, other = torch.randn(2, 4, 96, 96), torch.randn(2, 4, 96, 96)
    j = torch.randn(2, 8)
    z, z0 = m.encoder(other, obs, j), m.encoder(other, other, j)
    tok = torch.randint(1, 30, (2, 48))
    cam = torch.randn(1, 13).expand(2, -1)
    with torch.no_grad():
        logits, roles = m.decode_plan(z, tok, z0=z0, with_roles=True, cam=cam)
        assert logits.shape == (2, 15, 3, 5) and roles.shape == (2, 2, 4)  # three placements
        # the roles depend on the scene the instruction describes, not on the current one
        _, roles_same = m.decode_plan(z.flip(0), tok, z0=z0, with_roles=True, cam=cam)
        _, roles_other = m.decode_plan(z, tok, z0=z0.flip(0), with_roles=True, cam=cam)
    assert torch.allclose(roles, roles_same)
    assert not torch.allclose(roles, roles_other)


def test_stage_two_options_leave_stage_one_unchanged():
    """The decoder's keypoint context and the resolver draw from their own random stream:
    every other part starts identically, and the global random state is untouched, so
    stage 1 trains bitwise the same with or without them."""
    torch.manual_seed(3)
    plain = DreamCell(DreamCellConfig(vocab_size=30, plan_keypoints=False, referents=False))
    after_plain = torch.get_rng_state()
    torch.manual_seed(3)
    full = DreamCell(DreamCellConfig(vocab_size=30))
    assert torch.equal(torch.get_rng_state(), after_plain)
    a, b = plain.state_dict(), full.state_dict()
    extra = {k for k in b if k not in a}
    assert extra and all(k.startswith(("plan_context.", "referents.")) for k in extra)
    assert all(torch.equal(a[k], b[k]) for k in a)
