"""Bad input is refused before anything runs or is written, with a message naming the fix."""

from __future__ import annotations

import pytest

from lerobot_mila.data.collect import collect, main, make_spec


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"repo_id": "no_namespace"}, r"namespace/name"),
        ({"repo_id": "a/b/c"}, r"namespace/name"),
        ({"object_set": "kitchen"}, r"--object-set train or --object-set test"),
        ({"episodes": 0}, r"--episodes 0: the number of episodes per object must be a positive integer"),
        ({"episodes": -3}, r"positive integer"),
        ({"image_size": 16}, r"between 32 and 1024 pixels \(for example --image-size 128\)"),
        ({"image_size": "2000x128"}, r"image height 2000 is not supported"),
        ({"image_size": "big"}, r"HEIGHTxWIDTH"),
        ({"variant": "foggy"}, r"choose --variant from clean, occlusion"),
        ({"workers": 0}, r"--workers 0 must be a positive integer"),
        ({"push_to_hub": True}, r"--push-to-hub needs .* --repo-id"),
        ({"checkpoint_every": -1}, r"--checkpoint-every"),
    ],
)
def test_bad_input_is_refused_up_front(kwargs, message, tmp_path):
    root = tmp_path / "never"
    with pytest.raises(ValueError, match=message):
        collect("meta", root=root, progress=False, **kwargs)
    assert not root.exists()


def test_skills_only_in_the_clean_variant_and_unknown_kinds():
    with pytest.raises(ValueError, match="drop --variant occlusion"):
        make_spec("skills", variant="occlusion")
    with pytest.raises(ValueError, match="meta, one-shot, skills"):
        make_spec("everything")


def test_defaults_of_the_three_kinds():
    meta, one_shot, skills = make_spec("meta"), make_spec("one-shot"), make_spec("skills")
    assert (meta.object_set, meta.episodes, len(meta.objects), meta.target_episodes) == ("train", 10, 18, 180)
    assert (one_shot.object_set, one_shot.episodes, one_shot.target_episodes) == ("test", 1, 6)
    assert (skills.object_set, skills.episodes, skills.target_episodes) == ("train", 6, 24)
    assert (meta.image_height, meta.image_width, meta.variant) == (128, 128, "clean")
    wide = make_spec("meta", image_size="96x64")
    assert (wide.image_height, wide.image_width) == (96, 64)


def test_command_line_errors_exit_2_with_the_message(tmp_path, capsys):
    assert main(["meta", "--episodes", "0", "--root", str(tmp_path / "x")]) == 2
    assert "positive integer" in capsys.readouterr().err
    assert main(["one-shot", "--repo-id", "nonamespace", "--root", str(tmp_path / "x")]) == 2
    assert "namespace/name" in capsys.readouterr().err
