// The WebSocket to the device: hello with the token, reconnect with back-off, link statistics.
import { hello, command } from './protocol.js';

export class Connection {
  constructor(url, handlers) {
    this.url = url;
    this.handlers = handlers; // {onText(obj), onBinary(ArrayBuffer), onState(state, detail)}
    this.token = '';
    this.ws = null;
    this.nextId = 1;
    this.pending = new Map(); // command id -> {resolve}
    this.attempt = 0;
    this.timer = null;
    this.role = 'view';
    this.stats = { bytesRx: 0, messagesRx: 0, connects: 0, since: performance.now(), latencies: [], triggerLatencies: [] };
  }

  // Receipt time minus the server's publish time (`latencies`) and minus the frame's trigger
  // (`triggerLatencies`, when the device stamps it), in ms. Both clocks are the device's and
  // this phone's: meaningful only where they agree (the tests run both on one machine).
  noteLatency(msg) {
    const now = Date.now();
    const keep = (list, v) => {
      list.push(v);
      if (list.length > 4000) list.splice(0, list.length - 4000);
    };
    if (typeof msg.t_pub_ms === 'number') keep(this.stats.latencies, now - msg.t_pub_ms);
    // Only a status about a new frame: one repeated while the camera is silent is not a sample.
    if (msg.t_trigger_ms > 0 && msg.t_trigger_ms !== this.lastTriggerMs) {
      keep(this.stats.triggerLatencies, now - msg.t_trigger_ms);
    }
    this.lastTriggerMs = msg.t_trigger_ms;
  }

  setToken(token) {
    this.token = token || '';
    if (this.ws && this.ws.readyState === WebSocket.OPEN) this.ws.send(hello(this.token));
  }

  open() {
    clearTimeout(this.timer);
    this.handlers.onState('connecting');
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (e) {
      this.retry();
      return;
    }
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    ws.onopen = () => {
      this.attempt = 0;
      this.stats.connects++;
      ws.send(hello(this.token));
      this.handlers.onState('open');
    };
    ws.onmessage = (ev) => {
      this.stats.messagesRx++;
      if (typeof ev.data === 'string') {
        this.stats.bytesRx += ev.data.length;
        let msg;
        try {
          msg = JSON.parse(ev.data);
        } catch (e) {
          return;
        }
        if (msg.type === 'status') this.noteLatency(msg);
        if (msg.type === 'hello') this.role = msg.role;
        if ((msg.type === 'reply' || msg.type === 'error') && this.pending.has(msg.id)) {
          this.pending.get(msg.id)(msg);
          this.pending.delete(msg.id);
        }
        this.handlers.onText(msg);
      } else {
        this.stats.bytesRx += ev.data.byteLength;
        this.handlers.onBinary(ev.data);
      }
    };
    ws.onclose = () => {
      if (this.ws !== ws) return;
      this.ws = null;
      this.role = 'view';
      for (const resolve of this.pending.values()) {
        resolve({ type: 'error', ok: false, code: 'disconnected', message: 'connection lost' });
      }
      this.pending.clear();
      this.retry();
    };
    ws.onerror = () => {}; // onclose follows
  }

  // Back-off 0.5 s, 1 s, 2 s ... capped at 5 s, with jitter so phones do not reconnect in step.
  retry() {
    const delay = Math.min(5000, 500 * 2 ** this.attempt) * (0.8 + 0.4 * Math.random());
    this.attempt = Math.min(this.attempt + 1, 10);
    this.handlers.onState('reconnecting', delay);
    this.timer = setTimeout(() => this.open(), delay);
  }

  // Sends a command; resolves with the reply or error message.
  send(cmd, args) {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) {
      return Promise.resolve({ type: 'error', ok: false, code: 'disconnected', message: 'not connected' });
    }
    const id = this.nextId++;
    return new Promise((resolve) => {
      this.pending.set(id, resolve);
      this.ws.send(command(id, cmd, args));
    });
  }
}
