# Compares the images of two bags topic by topic (pixels that differ, depth validity, mean):
# python3 tools/bag_diff.py a.mcap b.mcap  (pip install mcap mcap-ros2-support numpy)
import sys, numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
def load(p):
    out = {}
    with open(p, 'rb') as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        for sch, ch, msg, dec in r.iter_decoded_messages():
            if not hasattr(dec, 'encoding'): continue
            dt = {'rgb8': np.uint8, '16UC1': np.uint16, 'mono16': np.uint16, 'mono8': np.uint8}[dec.encoding]
            a = np.frombuffer(bytes(dec.data), dtype=dt).reshape(dec.height, dec.width, -1).astype(np.int64)
            out.setdefault(ch.topic, []).append(a)
    return out
A, B = load(sys.argv[1]), load(sys.argv[2])
for t in sorted(A):
    a, b = np.stack(A[t]), np.stack(B[t])
    d = np.abs(a - b)
    line = f"{t}: {len(A[t])} images, pixels differing {100*np.mean(d.max(axis=-1) > 0):.3f} %, max |diff| {d.max()}, mean {a.mean():.3f} vs {b.mean():.3f}"
    if 'depth' in t:
        va, vb = a > 0, b > 0
        both = va & vb
        line += f"; valid {100*va.mean():.2f} % vs {100*vb.mean():.2f} %, validity flips {100*np.mean(va != vb):.3f} %, |dz| on both-valid: >1 mm {100*np.mean(d[both] > 1):.4f} %"
    print(line)
