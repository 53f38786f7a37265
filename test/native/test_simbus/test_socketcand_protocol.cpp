// socketcand text codec: the exact strings python-can sends and parses.
#include <gtest/gtest.h>

#include <string>

#include "simbus/socketcand_protocol.h"

namespace sc = cbla::simbus::socketcand;

namespace {

std::string fmt(const bus::CanFrame& f, uint64_t ts) {
  char buf[sc::kMaxFrameText];
  const size_t n = sc::format_frame(f, ts, buf, sizeof buf);
  return std::string(buf, n);
}

// Feeds a whole string, returns the bodies of complete messages.
std::vector<std::string> split(sc::MessageSplitter& s, const std::string& in, bool* overflow = nullptr) {
  std::vector<std::string> out;
  for (char c : in) {
    const auto ev = s.feed(c);
    if (ev == sc::MessageSplitter::Event::kMessage) out.emplace_back(s.body(), s.body_len());
    if (ev == sc::MessageSplitter::Event::kOverflow && overflow != nullptr) *overflow = true;
  }
  return out;
}

sc::Command parse(const std::string& body) { return sc::parse_command(body.data(), body.size()); }

}  // namespace

TEST(SocketcandProtocol, FormatsFrameLikeSocketcand) {
  bus::CanFrame f;
  f.id = 0x00000100;
  f.len = 3;
  f.data[0] = 0x01;
  f.data[1] = 0xAB;
  f.data[2] = 0xff;
  EXPECT_EQ(fmt(f, 1234567), "< frame 00000100 1.234567 01ABFF >");
  f.id = 0x1FFFFFFF;
  f.len = 8;
  for (int i = 0; i < 8; ++i) f.data[i] = static_cast<uint8_t>(0x11 * i);
  EXPECT_EQ(fmt(f, 5), "< frame 1FFFFFFF 0.000005 0011223344556677 >");
  // No data: both spaces stay, python-can reads parts[2] unconditionally.
  f.len = 0;
  f.id = 0x7;
  EXPECT_EQ(fmt(f, 1000000), "< frame 00000007 1.000000  >");
  // Largest timestamp still fits the buffer.
  f.len = 8;
  EXPECT_EQ(fmt(f, UINT64_MAX), "< frame 00000007 18446744073709.551615 0011223344556677 >");
  // Invalid frames are refused.
  f.len = 9;
  EXPECT_EQ(fmt(f, 0), "");
  f.len = 1;
  f.id = 0x20000000;
  EXPECT_EQ(fmt(f, 0), "");
}

TEST(SocketcandProtocol, ParsesPythonCanSendFormat) {
  // python-can: f"< send {id:08X} {dlc:X} {' '.join(f'{x:x}' for x in data)} >"
  sc::MessageSplitter s;
  const auto msgs = split(s, "< send 01234567 3 1 a ff >< send 00000100 0  >< send 1FFFFFFF 8 0 1 2 3 4 5 6 7 >");
  ASSERT_EQ(msgs.size(), 3u);
  sc::Command c = parse(msgs[0]);
  ASSERT_EQ(c.kind, sc::CommandKind::kSend);
  EXPECT_EQ(c.frame.id, 0x01234567u);
  ASSERT_EQ(c.frame.len, 3u);
  EXPECT_EQ(c.frame.data[0], 0x01);
  EXPECT_EQ(c.frame.data[1], 0x0A);
  EXPECT_EQ(c.frame.data[2], 0xFF);
  c = parse(msgs[1]);
  ASSERT_EQ(c.kind, sc::CommandKind::kSend);
  EXPECT_EQ(c.frame.len, 0u);
  c = parse(msgs[2]);
  ASSERT_EQ(c.kind, sc::CommandKind::kSend);
  EXPECT_EQ(c.frame.id, 0x1FFFFFFFu);
  EXPECT_EQ(c.frame.data[7], 7);
  EXPECT_EQ(s.garbage_bytes(), 0u);
}

TEST(SocketcandProtocol, HandshakeCommands) {
  sc::Command c = parse(" open can0 ");
  ASSERT_EQ(c.kind, sc::CommandKind::kOpen);
  EXPECT_STREQ(c.channel, "can0");
  EXPECT_EQ(parse(" rawmode ").kind, sc::CommandKind::kRawMode);
  EXPECT_EQ(parse(" bcmmode ").kind, sc::CommandKind::kBcmMode);
  EXPECT_EQ(parse(" echo ").kind, sc::CommandKind::kEcho);
  EXPECT_EQ(parse(" subscribe 0 0 123 ").kind, sc::CommandKind::kUnknown);
  EXPECT_EQ(parse(" open ").kind, sc::CommandKind::kMalformed);
  EXPECT_EQ(parse(" open can0 can1 ").kind, sc::CommandKind::kMalformed);
  EXPECT_EQ(parse(" open averyveryverylongname ").kind, sc::CommandKind::kMalformed);
  EXPECT_EQ(parse(" open ca/n0 ").kind, sc::CommandKind::kMalformed);
  EXPECT_EQ(parse(" rawmode now ").kind, sc::CommandKind::kMalformed);
  EXPECT_EQ(parse("   ").kind, sc::CommandKind::kMalformed);
}

TEST(SocketcandProtocol, RejectsBadSends) {
  const char* bad[] = {
      " send 123 1 ff ",                      // standard id: this bus is extended-only
      " send 20000000 1 ff ",                 // over 29 bits
      " send 0000010 1 ff ",                  // 7 digits
      " send 000000100 1 ff ",                // 9 digits
      " send 0000010G 1 ff ",                 // not hex
      " send 00000100 9 1 2 3 4 5 6 7 8 9 ",  // too long
      " send 00000100 2 ff ",                 // fewer bytes than LEN
      " send 00000100 1 ff 00 ",              // more bytes than LEN
      " send 00000100 1 100 ",                // byte over 2 digits
      " send 00000100 1 -1 ",
      " send 00000100 ",
      " send ",
      " send 00000100 1 f\x01 ",                    // control byte
      " send 00000100 1 \xff ",                     // non-ASCII
      " send 00000100 8 0 0 0 0 0 0 0 0 0 0 0 0 ",  // too many tokens
  };
  for (const char* b : bad) EXPECT_EQ(parse(b).kind, sc::CommandKind::kMalformed) << b;
}

TEST(SocketcandProtocol, SplitterCountsGarbageAndRestartsOnNestedOpen) {
  sc::MessageSplitter s(32);
  bool overflow = false;
  const std::string in("\r\n junk< send <  echo >\x00\x01 < rawmode >", 37);
  ASSERT_EQ(in.back(), '>');
  const auto msgs = split(s, in, &overflow);
  ASSERT_EQ(msgs.size(), 2u);
  EXPECT_EQ(msgs[0], "  echo ");
  EXPECT_EQ(msgs[1], " rawmode ");
  EXPECT_FALSE(overflow);
  // "junk" (4) + broken " send " (6, plus its '<') + 0x00 0x01 (2).
  EXPECT_EQ(s.garbage_bytes(), 4u + 7u + 2u);
  EXPECT_EQ(s.garbage_messages(), 1u);
}

TEST(SocketcandProtocol, SplitterReportsOverlongMessage) {
  sc::MessageSplitter s(16);
  bool overflow = false;
  auto msgs = split(s, "< 0123456789abcdef >", &overflow);  // 18 bytes of body
  EXPECT_TRUE(overflow);
  EXPECT_TRUE(msgs.empty());
  overflow = false;
  sc::MessageSplitter t(16);
  msgs = split(t, "< 0123456789abcd >", &overflow);  // exactly 16
  EXPECT_FALSE(overflow);
  ASSERT_EQ(msgs.size(), 1u);
}
