"""Builds weights-format/manifest.json from the TF-named tensors of the released graph.

The mapping is mechanical (see weights-format/README.md):
  - scope separators '/' become '.';
  - 'weights' -> 'weight', squeezed from TF [1,1,in,out] / [1,in,out] to [in,out];
  - 'biases' -> 'bias';
  - BatchNorm stays unfolded: 'bn.gamma', 'bn.beta', 'bn.moving_mean', 'bn.moving_variance'.
Run: python3 weights-format/make_manifest.py ../shared/fixtures/official-graph-ft3d/weights-tfnames.safetensors
"""
import json, struct, sys, pathlib

def tf_to_ours(tf_name, tf_shape):
    parts = tf_name.split('/')
    leaf = parts[-1]
    if leaf == 'weights':
        parts[-1] = 'weight'
        shape = [d for d in tf_shape[:-2] if d != 1] + tf_shape[-2:]
        assert len(shape) == 2, (tf_name, tf_shape)
    elif leaf == 'biases':
        parts[-1] = 'bias'
        shape = list(tf_shape)
    else:
        shape = list(tf_shape)
    return '.'.join(parts), shape

def main(path):
    with open(path, 'rb') as f:
        n = struct.unpack('<Q', f.read(8))[0]
        header = json.loads(f.read(n))
    header.pop('__metadata__', None)
    tensors = []
    for tf_name in sorted(header):
        tf_shape = header[tf_name]['shape']
        name, shape = tf_to_ours(tf_name, tf_shape)
        tensors.append({'name': name, 'shape': shape, 'tf_name': tf_name, 'tf_shape': tf_shape})
    out = {
        'format_version': 1,
        'network': 'halflow',
        'dtype': 'F32',
        'count': len(tensors),
        'tensors': tensors,
    }
    dst = pathlib.Path(__file__).with_name('manifest.json')
    # One tensor per line: diff-friendly and greppable.
    rows = ',\n'.join('  ' + json.dumps(t) for t in tensors)
    head = json.dumps({k: v for k, v in out.items() if k != 'tensors'})[:-1]
    dst.write_text(head + ', "tensors": [\n' + rows + '\n]}\n')
    print(f'wrote {dst}: {len(tensors)} tensors')

if __name__ == '__main__':
    main(sys.argv[1])
