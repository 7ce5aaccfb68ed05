"""Random-shift augmentation: moves content by whole pixels, one offset per sample, frames together."""
import torch

from robustbench_sf.policies.nn.image_aug import random_shift


def _images(b=6, t=2, h=16, w=16):
    g = torch.Generator().manual_seed(0)
    return torch.randint(0, 256, (b, t, h, w, 3), generator=g, dtype=torch.uint8)


def test_shift_is_an_integer_translation_shared_by_the_frames_of_a_sample():
    x = _images()
    y = random_shift(x, 3, torch.Generator().manual_seed(1))
    assert y.shape == x.shape and y.dtype == x.dtype
    moved = 0
    for i in range(x.shape[0]):
        found = [(dy, dx) for dy in range(-3, 4) for dx in range(-3, 4)
                 if torch.equal(y[i, :, 3:-3, 3:-3], x[i, :, 3 + dy:13 + dy, 3 + dx:13 + dx])]
        assert len(found) == 1  # the interior is exactly the input moved by one offset, both frames alike
        moved += found[0] != (0, 0)
    assert moved >= 3  # offsets are drawn, not fixed


def test_zero_pad_is_the_identity_and_the_generator_makes_it_reproducible():
    x = _images()
    assert random_shift(x, 0) is x
    a = random_shift(x, 4, torch.Generator().manual_seed(7))
    b = random_shift(x, 4, torch.Generator().manual_seed(7))
    assert torch.equal(a, b)
