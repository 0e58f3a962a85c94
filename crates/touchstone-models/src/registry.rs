//! Model names of the CLI contract (`haptr-light` … `haptr2-large`).

use crate::haptr::HaptrConfig;
use crate::{ModelError, Result};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Size {
    Light,
    Base,
    Large,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModelName {
    /// HAPTR2 (with the Modality Attention Layer) rather than HAPTR.
    pub modality_attention: bool,
    pub size: Size,
}

pub const MODEL_NAMES: &[&str] =
    &["haptr-light", "haptr-base", "haptr-large", "haptr2-light", "haptr2-base", "haptr2-large"];

impl ModelName {
    pub fn parse(name: &str) -> Result<ModelName> {
        let (family, size) = name
            .split_once('-')
            .ok_or_else(|| unknown(name))?;
        let modality_attention = match family {
            "haptr" => false,
            "haptr2" => true,
            _ => return Err(unknown(name)),
        };
        let size = match size {
            "light" => Size::Light,
            "base" => Size::Base,
            "large" => Size::Large,
            _ => return Err(unknown(name)),
        };
        Ok(ModelName { modality_attention, size })
    }

    pub fn as_str(&self) -> &'static str {
        let i = self.modality_attention as usize * 3
            + match self.size {
                Size::Light => 0,
                Size::Base => 1,
                Size::Large => 2,
            };
        MODEL_NAMES[i]
    }

    /// (encoder layers, attention heads) of the thesis's variants.
    pub fn layers_heads(&self) -> (usize, usize) {
        match self.size {
            Size::Light => (2, 4),
            Size::Base => (4, 8),
            Size::Large => (8, 8),
        }
    }

    /// The architecture for an input of `seq_len` steps, `channels` channels, `classes` classes
    /// and the given modalities (channel indices), with the thesis's widths.
    pub fn config(&self, seq_len: usize, channels: usize, classes: usize, modalities: Vec<Vec<usize>>) -> HaptrConfig {
        let (layers, heads) = self.layers_heads();
        HaptrConfig::new(channels, seq_len, classes, heads, layers)
            .with_modalities(modalities)
            .with_modality_attention(self.modality_attention)
    }
}

fn unknown(name: &str) -> ModelError {
    ModelError::Invalid(format!("unknown model `{name}`; expected one of {}", MODEL_NAMES.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for n in MODEL_NAMES {
            assert_eq!(ModelName::parse(n).unwrap().as_str(), *n);
        }
        assert!(ModelName::parse("haptr3-light").is_err());
        assert!(ModelName::parse("tcn").is_err());
    }
}
