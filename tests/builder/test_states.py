"""Structural states (l = 1): child state = f(parent state, slot), checked on a real patch."""
import numpy as np

from trihex_builder import states as S


def test01_propagated_states_equal_direct_rings(tiling):
    """Rings computed directly on a level-3 patch equal those propagated from the root state."""
    rules = tiling.irregular
    root = int(rules.root_types[3])
    memo = {}

    def kids(state):
        if state not in memo:
            memo[state] = S.child_states(rules, state)
        return memo[state]

    a, t = rules.root_anchor(root), np.array([root])
    st = [(root, ())]
    for level in range(3):
        st = [c for s in st for c in kids(s)]
        a, t = rules.subdivide(a, t)
        direct = S.rings(rules, a, t, np.arange(len(t)) if level < 2 else np.arange(0, len(t), 7))
        got = st if level < 2 else st[::7]
        assert direct == got, f"level {level + 1}"
        assert [s[0] for s in st] == t.tolist()
    # interior tiles have full rings (3..10 neighbours); the root's border ones partial rings
    sizes = np.array([len(s[1]) for s in st])
    assert sizes.max() <= 12 and np.median(sizes) >= 5
