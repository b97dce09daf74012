// The cameras panel's video column (web/panels/video_status.js). Plain `node --test`.
import test from 'node:test';
import assert from 'node:assert/strict';
import { videoProblem, videoSummary } from '../../web/panels/video_status.js';

test('a camera without a video block has no feed', () => {
  assert.equal(videoSummary(null), '—');
});

test('a pulled stream shows its rate, reconnects and drops', () => {
  const status = { state: 'running', frames_received: 120, frames_dropped: 6,
    source: { state: 'streaming', fps: 10.249, reconnects: 1, last_error: null } };
  assert.equal(videoSummary(status), 'streaming 10.2 fps · 1 reconnect · 6 of 120 dropped');
});

test('a stream backing off says so, with its error in the tooltip', () => {
  const status = { state: 'waiting for frames', frames_received: 0, frames_dropped: 0,
    source: { state: 'backing_off', fps: null, reconnects: 3, last_error: 'could not connect to rtsp://***@cam/1' } };
  assert.equal(videoSummary(status), 'backing off · 3 reconnects');
  assert.equal(videoProblem(status), 'could not connect to rtsp://***@cam/1');
});

test('a pushing camera and one without a detector', () => {
  assert.equal(videoSummary({ state: 'running', frames_received: 31, frames_dropped: 0 }), 'pushed · none dropped');
  assert.equal(videoSummary({ state: 'waiting for frames', frames_received: 0, frames_dropped: 0 }), 'waiting for frames');
  const none = { state: 'needs a detector', detail: 'start it with --detector-model MODEL.onnx' };
  assert.equal(videoSummary(none), 'needs a detector');
  assert.match(videoProblem(none), /--detector-model/);
});
