// Label thinning (web/viewer/hud.js): measurements and cameras always show; other labels only where
// they clear the ones already placed. Plain `node --test`, no packages.
import test from 'node:test';
import assert from 'node:assert/strict';
import { thinLabels } from '../../web/viewer/hud.js';

const label = (key, x, y, className = 'st-label', text = '…abcde') => ({ key, text, x, y, className });

test('overlapping object labels give way to the first one placed', () => {
  const out = thinLabels([label('a', 100, 100), label('b', 110, 104), label('c', 300, 100)]).map((l) => l.key);
  assert.deepEqual(out, ['a', 'c']);
});

test('labels side by side or stacked clear of each other all stay', () => {
  const out = thinLabels([label('a', 100, 100), label('b', 100, 80), label('c', 170, 100)]).map((l) => l.key);
  assert.deepEqual(out, ['a', 'b', 'c']);
});

test('cameras and measurements stay even over each other, and push objects out', () => {
  const labels = [label('o', 100, 100), label('cam', 102, 100, 'st-label st-label-camera', 'cam0'), label('m', 104, 100, 'st-label st-label-measure', '12.3 m')];
  assert.deepEqual(thinLabels(labels).map((l) => l.key), ['cam', 'm']);
});
