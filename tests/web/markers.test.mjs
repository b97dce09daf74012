// Object markers (web/viewer/markers.js): what the labels say about each object. Plain
// `node --test tests/web/`.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import { ObjectMarkers } from '../../web/viewer/markers.js';

const at = (id, extra) => ({ id, class: 'person', position: [1, 2, 0], ...extra });

test('labels say which objects are predicted, degraded, or replayed from history before smoothing', () => {
  const markers = new ObjectMarkers();
  markers.set([
    at('live'),
    at('smoothed', { smoothed: true }),
    at('fresh', { smoothed: false }),
    at('coasting', { predicted: true, smoothed: false }),
    at('occluded', { degraded: true }),
  ]);
  const { labels, sprites } = markers.build();
  const text = Object.fromEntries(labels.map((l) => [l.key.slice('object:'.length), l.text]));
  assert.deepEqual(text, {
    live: 'live',
    smoothed: 'smoothed',
    fresh: 'fresh (unsmoothed)',
    coasting: 'coasting (predicted, unsmoothed)',
    occluded: 'occluded (degraded)',
  });
  // Only the estimate's own doubts (predicted, degraded) hollow the marker out.
  assert.deepEqual(sprites.map((s) => s.shape), ['disc', 'disc', 'disc', 'ring', 'ring']);
});
