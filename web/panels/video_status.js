// One line for a camera's video feed (`GET /api/v1/cameras/{id}/video`), for the cameras panel:
// what state it is in, how fast it streams and how much the detector could not keep up with.
// Pure, so node's test runner checks it without a browser.

/** `status` is the feed document, or null for a camera without a `video` block. */
export function videoSummary(status) {
  if (!status) return '—';
  if (status.state === 'needs a detector') return 'needs a detector';
  const src = status.source;
  const parts = [];
  if (src) {
    parts.push(src.state === 'streaming' && src.fps ? `${src.state} ${src.fps.toFixed(1)} fps` : src.state.replace('_', ' '));
    if (src.reconnects > 0) parts.push(`${src.reconnects} reconnect${src.reconnects === 1 ? '' : 's'}`);
  } else {
    parts.push(status.frames_received > 0 ? 'pushed' : 'waiting for frames');
  }
  if (status.frames_received > 0) {
    const lost = status.frames_dropped;
    parts.push(lost > 0 ? `${lost} of ${status.frames_received} dropped` : 'none dropped');
  }
  if (status.state === 'stopped') parts.push('stopped');
  return parts.join(' · ');
}

/** The feed's last error, for the row's tooltip. */
export function videoProblem(status) {
  return status?.last_error ?? status?.source?.last_error ?? status?.detail ?? '';
}
