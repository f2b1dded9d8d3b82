"""Extra error of the exported masked-sum construct vs focalnav's masked global_sum (levels 1, 3).

B = |full-range camera| on a 256 x 256 chip, mask = egomotion's region (margin 8). Per seed, the
construct's C (bus(C); WHERE(mask); mov(C, B); ALL()) summed exactly, minus the exact masked sum
of B on the same chip: the error the construct adds before the sum's own error. Then the chip
time of egomotion as a focalnav kernel and exported. Run by hand; docs/scamp5.md quotes it."""
import cv2
import numpy as np
from skimage import data

from focalnav.ppa.chip import PPA, ChipConfig

img = cv2.resize(data.camera(), (256, 256), interpolation=cv2.INTER_AREA).astype(np.float32)
for level in (1, 3):
    extra, exact_sums = [], []
    for seed in range(20):
        ppa = PPA(ChipConfig(height=256, width=256), error=level, rng=seed, fused=False)
        ppa.capture(img / 255, full_range=True)
        ppa.mov("A", "PIX")
        ppa.abs("B", "A")
        ppa.load_rect("R11", 8, 8, 247, 247)
        ppa.bus_zero("C")
        ppa.copy("FLAG", "R11")
        ppa.bus("NEWS", "B")
        ppa.bus("C", "NEWS")
        ppa.all()
        b, c, m = ppa.peek("B"), ppa.peek("C"), ppa.peek("R11")
        exact = float(np.clip(b, -128, 127)[m].sum(dtype=np.float64))
        extra.append(float(np.clip(c, -128, 127).sum(dtype=np.float64)) - exact)
        exact_sums.append(exact)
    extra = np.array(extra)
    s = np.mean(exact_sums)
    print(f"level {level}: construct - masked sum: mean {extra.mean():+.1f} LSB, std {extra.std():.1f} LSB"
          f" (masked sum {s:.0f} LSB; the sum's own 1 % relative error: std {0.01 * s:.0f} LSB)")

# chip time of egomotion (default search) as a focalnav kernel and exported (level 0)
from focalnav.ppa.sdk import run_program  # noqa: E402
from focalnav.ppa.sdk.export import record_kernel, to_kernel_text  # noqa: E402

frames = [img, np.roll(img, (1, -3), axis=(0, 1))]
rec = record_kernel("egomotion", frames)
exported = run_program(to_kernel_text(rec).text, frames).counts
print(f"egomotion 256 x 256: kernel {rec.ppa.counts().chip_time_s * 1e6:.1f} us, "
      f"exported {exported.chip_time_s * 1e6:.1f} us of chip time")
