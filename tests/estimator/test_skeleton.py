import itertools

from estimator import skeleton as sk


def test_order_matches_the_mano_mediapipe_contract():
    assert sk.NUM_JOINTS == 21 == len(sk.JOINT_NAMES) == len(sk.PARENTS)
    assert sk.JOINT_NAMES[0] == "wrist"
    assert sk.JOINT_NAMES[1:5] == ("thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip")
    assert sk.JOINT_NAMES[5:9] == ("index_mcp", "index_pip", "index_dip", "index_tip")
    assert sk.JOINT_NAMES[9] == "middle_mcp" and sk.JOINT_NAMES[13] == "ring_mcp"
    assert sk.JOINT_NAMES[17:] == ("little_mcp", "little_pip", "little_dip", "little_tip")
    assert sk.TIPS == (4, 8, 12, 16, 20)


def test_parents_chains_and_bones_form_one_tree():
    assert sk.PARENTS[0] == -1
    for finger, chain in sk.FINGER_CHAINS.items():
        assert sk.PARENTS[chain[0]] == sk.WRIST
        for a, b in itertools.pairwise(chain):
            assert sk.PARENTS[b] == a
        assert all(sk.finger_of(j) == finger for j in chain)
    assert len(sk.BONES) == 20
    assert all(p < c for p, c in sk.BONES)  # parents come first: a topological order
    assert sk.finger_of(0) is None
