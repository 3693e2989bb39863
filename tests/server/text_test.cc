// The object-name rule and Printable (server/text.h).
#include "text.h"

#include <gtest/gtest.h>

#include <string>

namespace mugshot::server {
namespace {

TEST(ObjectNameTest, OrdinaryNamesPass) {
  for (const char* name :
       {"mug", "big mug", "cow_mug-2", "Tasse groß", "杯子", "unknown_mug",
        "a"}) {
    EXPECT_TRUE(ValidateObjectName(name).ok()) << name;
  }
  EXPECT_TRUE(ValidateObjectName(std::string(kMaxObjectNameBytes, 'x')).ok());
}

TEST(ObjectNameTest, TheUnknownLabelIsReservedInAnyCase) {
  for (const char* name : {"unknown", "Unknown", "UNKNOWN", "uNkNoWn"}) {
    const Status s = ValidateObjectName(name);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << name;
    EXPECT_NE(s.message().find("reserved"), std::string::npos) << s.message();
  }
}

TEST(ObjectNameTest, EachRuleRefusesWithItsReason) {
  struct Case {
    std::string name;
    const char* reason;
  };
  const Case cases[] = {
      {"", "empty"},
      {std::string(kMaxObjectNameBytes + 1, 'x'), "129 bytes"},
      {"mug\n", "control character U+000A"},
      {"mug\x1b[2J", "control character U+001B"},
      {"\xff", "not valid UTF-8"},
      {" ", "white space"},
      {"   ", "white space"},
      {" mug", "white space"},
      {"mug ", "white space"},
      {"mug\xc2\xa0", "white space"},          // no-break space
      {"gel\xe2\x80\xae" "exe", "U+202E"},      // right-to-left override
      {"mu\xe2\x80\x8bg", "U+200B"},            // zero-width space
      {"\xe2\x80\x8b", "U+200B"},
      {"\xef\xbb\xbfmug", "U+FEFF"},            // byte-order mark
      {"mu\xc2\xadg", "U+00AD"},                // soft hyphen
  };
  for (const Case& c : cases) {
    const Status s = ValidateObjectName(c.name);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << Printable(c.name);
    EXPECT_NE(s.message().find(c.reason), std::string::npos)
        << Printable(c.name) << ": " << s.message();
  }
}

TEST(ObjectNameTest, ALookupAcceptsWhatOlderVersionsStored) {
  EXPECT_TRUE(ValidateNameLookup("unknown").ok());
  EXPECT_TRUE(ValidateNameLookup(" mug ").ok());
  EXPECT_EQ(ValidateNameLookup("a\nb").code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ValidateNameLookup(std::string(10000, 'x')).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(ValidateNameLookup("").code(), StatusCode::kInvalidArgument);
}

TEST(PrintableTest, EscapesWhatCouldForgeALogLine) {
  EXPECT_EQ(Printable("mug"), "mug");
  EXPECT_EQ(Printable("Tasse groß"), "Tasse groß");
  EXPECT_EQ(Printable("a\nb"), "a\\nb");
  EXPECT_EQ(Printable("a\r\tb"), "a\\r\\tb");
  EXPECT_EQ(Printable("\x1b[31mred"), "\\x1b[31mred");
  EXPECT_EQ(Printable("back\\slash"), "back\\\\slash");
  EXPECT_EQ(Printable("gel\xe2\x80\xae" "exe"), "gel\\u{202e}exe");
  EXPECT_EQ(Printable("\xc2\x85"), "\\u{0085}");  // C1 next line
  EXPECT_EQ(Printable("bad\xff\xfe"), "bad\\xff\\xfe");
}

TEST(PrintableTest, CutsLongTextAndSaysHowLongItWas) {
  const std::string name(10000, 'x');
  const std::string p = Printable(name);
  EXPECT_EQ(p, std::string(kMaxEchoBytes, 'x') + "...(10000 bytes)");
  EXPECT_EQ(Printable(std::string(kMaxEchoBytes, 'y')),
            std::string(kMaxEchoBytes, 'y'));
}

}  // namespace
}  // namespace mugshot::server
