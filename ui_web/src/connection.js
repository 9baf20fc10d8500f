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
    this.stats = { bytesRx: 0, messagesRx: 0, connects: 0, since: performance.now(), latencies: [] };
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
        if (msg.type === 'status' && typeof msg.t_pub_ms === 'number') {
          const lat = this.stats.latencies;
          lat.push(Date.now() - msg.t_pub_ms);
          if (lat.length > 2000) lat.splice(0, lat.length - 2000);
        }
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
