// Closed-form checks of the history playback rule (web/panels/history.js): stored samples are shown
// exactly, times between them are interpolated linearly, nothing is shown outside an object's samples
// or across a gap. Plain `node --test`, no packages.
import test from 'node:test';
import assert from 'node:assert/strict';
import { lastAtOrBefore, positionAt } from '../../web/panels/history.js';

const track = (samples) => ({ t: Float64Array.from(samples, (s) => s[0]), points: samples.map(([t, x, y, z]) => ({ t, position: [x, y, z] })) });

test('lastAtOrBefore finds the bracketing sample', () => {
  const ts = [1, 2, 2.5, 4];
  assert.equal(lastAtOrBefore(ts, 0.5), -1);
  assert.equal(lastAtOrBefore(ts, 1), 0);
  assert.equal(lastAtOrBefore(ts, 2.4), 1);
  assert.equal(lastAtOrBefore(ts, 2.5), 2);
  assert.equal(lastAtOrBefore(ts, 9), 3);
  assert.equal(lastAtOrBefore([], 1), -1);
});

test('a stored sample is shown exactly where it was stored', () => {
  const tr = track([[10, 1, 2, 3], [10.1, 4, 5, 6], [10.2, 7, 8, 9]]);
  assert.deepEqual(positionAt(tr, 10.1).position, [4, 5, 6]);
  assert.deepEqual(positionAt(tr, 10.2).position, [7, 8, 9]);
  assert.deepEqual(positionAt(tr, 10).position, [1, 2, 3]);
});

test('between samples the position is interpolated linearly', () => {
  const tr = track([[0, 0, 0, 0], [1, 2, -4, 1]]);
  const p = positionAt(tr, 0.25).position;
  for (const [a, b] of p.map((v, k) => [v, [0.5, -1, 0.25][k]])) assert.ok(Math.abs(a - b) < 1e-12);
});

test('outside the samples or across a gap nothing is shown', () => {
  const tr = track([[0, 0, 0, 0], [1, 1, 0, 0], [5, 5, 0, 0]]);
  assert.equal(positionAt(tr, -0.1), null);
  assert.equal(positionAt(tr, 5.1), null);
  assert.equal(positionAt(tr, 3), null, 'a 4 s gap is not walked in a straight line');
  assert.deepEqual(positionAt(tr, 5).position, [5, 0, 0]);
});
