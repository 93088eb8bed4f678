// Host tests of the firmware reference library against vectors from the Python codec.
// Usage: test_firmware VECTORS.txt      (exit status 0 when every check passes)
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "refbike_fw.h"

using namespace refbike;
using Bytes = std::vector<uint8_t>;

static int g_checks = 0, g_failures = 0;
#define CHECK(cond, ...)                                              \
  do {                                                                \
    ++g_checks;                                                       \
    if (!(cond)) {                                                    \
      ++g_failures;                                                   \
      std::fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond); \
      std::fprintf(stderr, __VA_ARGS__);                              \
      std::fprintf(stderr, "\n");                                     \
    }                                                                 \
  } while (0)

static Bytes from_hex(const std::string& hex) {
  Bytes out;
  if (hex == "-") return out;
  for (size_t i = 0; i + 1 < hex.size(); i += 2) out.push_back(uint8_t(std::stoul(hex.substr(i, 2), nullptr, 16)));
  return out;
}

static bool close_to(double a, double b) { return std::fabs(a - b) <= 1e-4 + 1e-5 * std::fabs(b); }

// Feed `wire` byte by byte; return the result at the last byte and check none came earlier.
static FrameDecoder::Result feed_all(FrameDecoder& decoder, const Bytes& wire, int line) {
  FrameDecoder::Result result = FrameDecoder::Result::kNone;
  for (size_t i = 0; i < wire.size(); ++i) {
    result = decoder.feed(wire[i]);
    if (i + 1 < wire.size()) CHECK(result == FrameDecoder::Result::kNone, "line %d: early result at byte %zu", line, i);
  }
  return result;
}

struct PushState {
  Bytes table_image;
  uint32_t table_crc = 0;
  uint16_t n_rows = 0;
  TableStore store;
  bool activated = false;
};

static void apply_push_frame(PushState& st, const Frame& frame, int line) {
  uint32_t held = 0, crc = 0, active_crc = 0;
  bool verified = false;
  switch (frame.type) {
    case kStageBegin: {
      StageBeginMsg m{};
      CHECK(parse_stage_begin(frame.body, frame.body_length, &m), "line %d", line);
      CHECK(m.n_rows == st.n_rows && m.total_bytes == st.table_image.size() && m.image_crc == st.table_crc, "line %d: begin fields", line);
      CHECK(st.store.begin(m.transfer_id, m.n_rows, m.total_bytes, m.image_crc) == kOk, "line %d", line);
      CHECK(st.store.activate(m.transfer_id, m.image_crc, &active_crc) == kNotVerified, "line %d: activated an empty staging slot", line);
      break;
    }
    case kStageChunk: {
      StageChunkMsg m{};
      CHECK(parse_stage_chunk(frame.body, frame.body_length, &m), "line %d", line);
      CHECK(std::memcmp(m.data, st.table_image.data() + m.offset, m.length) == 0, "line %d: chunk bytes", line);
      CHECK(st.store.write(m.transfer_id, m.offset, m.data, m.length, &held) == kOk && held == m.offset + m.length, "line %d", line);
      if (held < st.table_image.size()) {
        CHECK(st.store.verify(m.transfer_id, &held, &crc, &verified) == kOk && !verified, "line %d: partial image verified", line);
        CHECK(st.store.activate(m.transfer_id, st.table_crc, &active_crc) == kNotVerified, "line %d: partial image activated", line);
      }
      break;
    }
    case kVerify: {
      VerifyMsg m{};
      CHECK(parse_verify(frame.body, frame.body_length, &m), "line %d", line);
      CHECK(st.store.verify(m.transfer_id, &held, &crc, &verified) == kOk, "line %d", line);
      CHECK(verified && crc == st.table_crc && held == st.table_image.size(), "line %d: verify crc %08x", line, crc);
      break;
    }
    case kActivate: {
      ActivateMsg m{};
      CHECK(parse_activate(frame.body, frame.body_length, &m), "line %d", line);
      CHECK(st.store.activate(m.transfer_id, m.image_crc, &active_crc) == kOk && active_crc == st.table_crc, "line %d", line);
      CHECK(st.store.activate(m.transfer_id, m.image_crc, &active_crc) == kOk, "line %d: repeated activate", line);
      const GainSlot* active = st.store.active();
      CHECK(active && active->n_rows == st.n_rows && std::memcmp(active->image, st.table_image.data(), st.table_image.size()) == 0, "line %d", line);
      st.activated = true;
      break;
    }
    default:
      break;  // HELLO, STATUS: nothing to store
  }
}

static void run_vectors(const char* path) {
  std::ifstream in(path);
  CHECK(in.good(), "cannot open %s", path);
  std::string text;
  PushState st;
  FrameDecoder decoder;
  int line = 0, counts[10] = {0};
  TableStore comp_store;  // the compensated (schema 2) table of the ctable vector
  while (std::getline(in, text)) {
    ++line;
    if (text.empty() || text[0] == '#') continue;
    std::istringstream fields(text);
    std::string kind;
    fields >> kind;
    if (kind == "crc32") {
      std::string data, expected;
      fields >> data >> expected;
      const Bytes bytes = from_hex(data);
      CHECK(crc32(bytes.data(), bytes.size()) == std::stoul(expected, nullptr, 16), "line %d", line);
      ++counts[0];
    } else if (kind == "cobs") {
      std::string raw_hex, encoded_hex;
      fields >> raw_hex >> encoded_hex;
      const Bytes raw = from_hex(raw_hex), encoded = from_hex(encoded_hex);
      Bytes out(cobs_max_encoded(raw.size()));
      const size_t n = cobs_encode(raw.data(), raw.size(), out.data(), out.size());
      CHECK(n == encoded.size() && std::memcmp(out.data(), encoded.data(), n) == 0, "line %d: encode", line);
      Bytes back(raw.size() + 1);
      const int32_t m = cobs_decode(encoded.data(), encoded.size(), back.data(), back.size());
      CHECK(m == int32_t(raw.size()) && std::memcmp(back.data(), raw.data(), raw.size()) == 0, "line %d: decode", line);
      ++counts[1];
    } else if (kind == "frame") {
      std::string wire_hex, body_hex;
      unsigned type = 0, seq = 0;
      fields >> wire_hex >> type >> seq >> body_hex;
      const Bytes wire = from_hex(wire_hex), body = from_hex(body_hex);
      CHECK(feed_all(decoder, wire, line) == FrameDecoder::Result::kFrame, "line %d", line);
      const Frame& f = decoder.frame();
      CHECK(f.type == type && f.seq == seq && f.body_length == body.size() &&
            std::memcmp(f.body, body.data(), body.size()) == 0, "line %d: decoded fields", line);
      uint8_t out[kMaxWire];
      const size_t n = encode_frame(uint8_t(type), uint16_t(seq), body.data(), body.size(), out, sizeof out);
      CHECK(n == wire.size() && std::memcmp(out, wire.data(), n) == 0, "line %d: encode_frame", line);
      ++counts[2];
    } else if (kind == "reject") {
      std::string wire_hex, reason;
      fields >> wire_hex >> reason;
      const FrameDecoder::Result r = feed_all(decoder, from_hex(wire_hex), line);
      const FrameDecoder::Result want = reason == "crc" ? FrameDecoder::Result::kCrcError
                                        : reason == "major" ? FrameDecoder::Result::kBadMajor
                                                            : FrameDecoder::Result::kFramingError;
      CHECK(r == want, "line %d: %s rejected as %d", line, reason.c_str(), int(r));
      ++counts[3];
    } else if (kind == "table") {
      std::string crc_hex, image_hex;
      fields >> st.n_rows >> crc_hex >> image_hex;
      st.table_crc = uint32_t(std::stoul(crc_hex, nullptr, 16));
      st.table_image = from_hex(image_hex);
      CHECK(crc32(st.table_image.data(), st.table_image.size()) == st.table_crc, "line %d", line);
      CHECK(validate_table_image(st.table_image.data(), st.n_rows), "line %d", line);
      ++counts[4];
    } else if (kind == "push") {
      std::string wire_hex;
      fields >> wire_hex;
      CHECK(feed_all(decoder, from_hex(wire_hex), line) == FrameDecoder::Result::kFrame, "line %d", line);
      apply_push_frame(st, decoder.frame(), line);
      ++counts[5];
    } else if (kind == "interp" || kind == "torque") {
      std::vector<double> v;
      double x;
      while (fields >> x) v.push_back(x);
      const GainSlot* active = st.store.active();
      CHECK(st.activated && active != nullptr, "line %d: no active table", line);
      if (!active) continue;
      if (kind == "interp") {
        CHECK(v.size() == 7, "line %d", line);
        const Gains g = gains_at(*active, float(v[0]));
        for (int k = 0; k < 4; ++k) CHECK(close_to(g.F[k], v[1 + k]), "line %d F%d %g != %g", line, k + 1, g.F[k], v[1 + k]);
        for (int k = 0; k < 2; ++k) CHECK(close_to(g.G[k], v[5 + k]), "line %d G%d %g != %g", line, k + 1, g.G[k], v[5 + k]);
        ++counts[6];
      } else {
        CHECK(v.size() == 7, "line %d", line);
        const float state[4] = {float(v[1]), float(v[2]), float(v[3]), float(v[4])};
        const float t = fork_torque(*active, float(v[0]), state, float(v[5]));
        CHECK(close_to(t, v[6]), "line %d torque %g != %g", line, t, v[6]);
        ++counts[7];
      }
    } else if (kind == "ctable") {
      std::string crc_hex, image_hex;
      unsigned n_rows = 0;
      fields >> n_rows >> crc_hex >> image_hex;
      const uint32_t crc = uint32_t(std::stoul(crc_hex, nullptr, 16));
      const Bytes image = from_hex(image_hex);
      uint32_t held = 0, computed = 0, active_crc = 0;
      bool verified = false;
      CHECK(image.size() == n_rows * kRowBytes + kCompensationBytes, "line %d: schema-2 length", line);
      CHECK(comp_store.begin(9, uint16_t(n_rows), uint32_t(image.size()), crc) == kOk, "line %d: begin", line);
      CHECK(comp_store.write(9, 0, image.data(), image.size(), &held) == kOk, "line %d: write", line);
      CHECK(comp_store.verify(9, &held, &computed, &verified) == kOk && verified, "line %d: verify", line);
      CHECK(comp_store.activate(9, crc, &active_crc) == kOk && active_crc == crc, "line %d: activate", line);
      CHECK(comp_store.active() && comp_store.active()->compensated, "line %d: block not recognised", line);
      ++counts[8];
    } else if (kind == "command") {
      std::vector<double> v;
      double x;
      while (fields >> x) v.push_back(x);
      const GainSlot* active = comp_store.active();
      CHECK(active != nullptr && v.size() == 8, "line %d", line);
      if (!active || v.size() != 8) continue;
      const double state[4] = {v[1], v[2], v[3], v[4]};
      const double t = compensated_command(*active, v[0], state, v[5], v[6]);
      CHECK(std::fabs(t - v[7]) <= 1e-9, "line %d command %.17g != %.17g", line, t, v[7]);
      ++counts[9];
    } else {
      CHECK(false, "line %d: unknown vector kind %s", line, kind.c_str());
    }
  }
  const char* names[10] = {"crc32", "cobs", "frame", "reject", "table", "push", "interp", "torque", "ctable", "command"};
  for (int k = 0; k < 10; ++k) {
    CHECK(counts[k] > 0, "no %s vectors in %s", names[k], path);
    std::printf("%s vectors: %d\n", names[k], counts[k]);
  }
}

// Store rules that need no vectors: refusals, corrupted staging, rollback, slot rotation.
static Bytes make_image(uint16_t n_rows, float scale, bool increasing = true) {
  Bytes image(n_rows * kRowBytes);
  for (uint16_t r = 0; r < n_rows; ++r) {
    for (size_t c = 0; c < kRowFloats; ++c) {
      const float v = c == 0 ? (increasing ? 1.0f + r : 10.0f - r) : scale * float(r + c);
      std::memcpy(image.data() + r * kRowBytes + 4 * c, &v, 4);
    }
  }
  return image;
}

static bool push(TableStore& store, uint16_t id, const Bytes& image, uint32_t declared_crc) {
  uint32_t held = 0, crc = 0, active_crc = 0;
  bool verified = false;
  const uint16_t n = uint16_t(image.size() / kRowBytes);
  if (store.begin(id, n, uint32_t(image.size()), declared_crc) != kOk) return false;
  for (size_t off = 0; off < image.size(); off += 50) {
    const size_t len = std::min<size_t>(50, image.size() - off);
    if (store.write(id, uint32_t(off), image.data() + off, len, &held) != kOk) return false;
  }
  if (store.verify(id, &held, &crc, &verified) != kOk || !verified) return false;
  return store.activate(id, declared_crc, &active_crc) == kOk;
}

static void run_store_rules() {
  static TableStore store;  // 21 kB: static, as on the Teensy
  uint32_t held = 0, crc = 0, active_crc = 0;
  bool verified = false;
  CHECK(store.active() == nullptr, "fresh store has a table");
  CHECK(store.rollback(&active_crc) == kNoPrevious, "rollback without previous");
  const Bytes a = make_image(5, 1.0f), b = make_image(9, 2.0f), c = make_image(3, 3.0f);
  CHECK(push(store, 1, a, crc32(a.data(), a.size())), "push a");
  CHECK(store.begin(2, 9, 9 * kRowBytes + 1, 0) == kTooLarge, "size mismatch accepted");
  CHECK(store.begin(2, 300, 300 * kRowBytes, 0) == kTooLarge, "300 rows accepted");
  // Out of order, wrong transfer, and a corrupted byte under the right declared CRC.
  CHECK(store.begin(2, 9, uint32_t(b.size()), crc32(b.data(), b.size())) == kOk, "begin b");
  CHECK(store.write(2, 28, b.data() + 28, 28, &held) == kOutOfOrder && held == 0, "gap accepted");
  CHECK(store.write(3, 0, b.data(), 28, &held) == kWrongTransfer, "foreign transfer accepted");
  Bytes corrupted = b;
  corrupted[100] ^= 0x04;
  CHECK(store.write(2, 0, corrupted.data(), corrupted.size() > 200 ? 200 : corrupted.size(), &held) == kOk, "write");
  CHECK(store.write(2, 200, corrupted.data() + 200, corrupted.size() - 200, &held) == kOk && held == b.size(), "write rest");
  CHECK(store.verify(2, &held, &crc, &verified) == kOk && !verified && crc != crc32(b.data(), b.size()), "corrupted image verified");
  CHECK(store.activate(2, crc32(b.data(), b.size()), &active_crc) == kNotVerified, "corrupted image activated");
  CHECK(store.active()->crc == crc32(a.data(), a.size()), "active table changed by a failed push");
  // A well-formed CRC over an invalid table (speeds decreasing) is refused by content.
  const Bytes bad = make_image(4, 1.0f, false);
  CHECK(!push(store, 4, bad, crc32(bad.data(), bad.size())), "decreasing speeds activated");
  CHECK(store.active()->crc == crc32(a.data(), a.size()), "active changed by invalid table");
  // Rotation: a, then b, then c; previous stays intact while the next one is staged.
  CHECK(push(store, 5, b, crc32(b.data(), b.size())), "push b");
  CHECK(store.previous() && std::memcmp(store.previous()->image, a.data(), a.size()) == 0, "previous is a");
  CHECK(store.begin(6, 3, uint32_t(c.size()), crc32(c.data(), c.size())) == kOk, "begin c");
  CHECK(store.write(6, 0, c.data(), c.size(), &held) == kOk, "write c");
  CHECK(std::memcmp(store.active()->image, b.data(), b.size()) == 0, "staging overwrote the active slot");
  CHECK(std::memcmp(store.previous()->image, a.data(), a.size()) == 0, "staging overwrote the previous slot");
  CHECK(store.verify(6, &held, &crc, &verified) == kOk && verified, "verify c");
  CHECK(store.activate(6, crc32(c.data(), c.size()) ^ 1, &active_crc) == kCrcMismatch, "activate with wrong crc");
  CHECK(store.activate(6, crc32(c.data(), c.size()), &active_crc) == kOk, "activate c");
  CHECK(store.rollback(&active_crc) == kOk && active_crc == crc32(b.data(), b.size()), "rollback to b");
  CHECK(store.rollback(&active_crc) == kOk && active_crc == crc32(c.data(), c.size()), "roll forward to c");
  // One row: constant gains; speeds outside the grid clamp.
  const GainSlot* slot = store.active();
  const Gains low = gains_at(*slot, -5.0f), high = gains_at(*slot, 99.0f);
  CHECK(low.F[0] == slot->value(0, 1) && high.F[0] == slot->value(2, 1), "clamping");
}

// A compensation block outside its bounds (a motor factor of 0 would divide by zero) is refused
// by content, like a table whose speeds decrease; the active table stays.
static void run_compensation_rules() {
  TableStore store;
  Bytes image = make_image(4, 1.0f);
  const float block[kCompensationFloats] = {0.82f, 1.0f, 1.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.05f};  // motor factor 0
  const uint8_t* raw = reinterpret_cast<const uint8_t*>(block);
  image.insert(image.end(), raw, raw + kCompensationBytes);
  uint32_t held = 0, computed = 0, active_crc = 0;
  bool verified = true;
  const uint32_t crc = crc32(image.data(), image.size());
  CHECK(store.begin(3, 4, uint32_t(image.size()), crc) == kOk, "schema-2 begin");
  CHECK(store.write(3, 0, image.data(), image.size(), &held) == kOk, "schema-2 write");
  CHECK(store.verify(3, &held, &computed, &verified) == kOk && !verified, "out-of-bounds block verified");
  CHECK(store.activate(3, crc, &active_crc) == kNotVerified && store.active() == nullptr, "out-of-bounds block activated");
  CHECK(store.begin(4, 4, uint32_t(4 * kRowBytes + 5), crc) == kTooLarge, "odd image length accepted");
}

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s VECTORS.txt\n", argv[0]);
    return 2;
  }
  run_vectors(argv[1]);
  run_store_rules();
  run_compensation_rules();
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
